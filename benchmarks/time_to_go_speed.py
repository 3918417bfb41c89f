"""What the time-to-go field costs, and how its error falls with the grid (issue 13).

    python benchmarks/time_to_go_speed.py [--repeats 3] [--json OUT]

The Table 3.1 stream (Eq. 3.1-3.4) with a heading boat at 15 m/s, start A = (80, 0),
goal B = (120, 200), the river between its banks over x in [0, 300] m.  For each grid
spacing: the median solve time over ``--repeats`` runs (one process, after one
untimed warm-up), the sweeps, T(A), and its error against the minimum-time OCP at
N = 200 (the reference; its own discretization error is far below the grid's).
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from pathlib import Path

import apf_ocp
from apf_ocp.time_to_go.field import time_to_go
from apf_ocp.world.vehicles import HeadingBoat

ROOT = Path(__file__).resolve().parents[1]
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"
SPACINGS = (4.0, 2.0, 1.0)
BOUNDS = (0.0, 300.0, 0.0, 200.0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    sc = apf_ocp.load_scenario(SAILBOAT, ["mission.finish='goal'"]).replace(vehicle=HeadingBoat(speed=15.0),
                                                                               wind=None)
    reference = apf_ocp.solve(sc.replace(ocp=apf_ocp.OCPSettings(nodes=200)), "ocp").t_f
    rows = []
    time_to_go(sc, resolution=8.0, bounds=BOUNDS)  # warm-up: imports, the model's Functions
    for h in SPACINGS:
        times, ttg = [], None
        for _ in range(args.repeats):
            tic = time.perf_counter()
            ttg = time_to_go(sc, resolution=h, bounds=BOUNDS)
            times.append(time.perf_counter() - tic)
        T = ttg(*sc.start)
        rows.append({"spacing_m": h, "nodes": int(ttg.values.size), "median_s": statistics.median(times),
                     "min_s": min(times), "sweeps": ttg.info["sweeps"], "T_A": T, "error_s": T - reference})
    print(f"reference: OCP at N = 200, t_f = {reference:.6f} s ({platform.processor() or platform.machine()})")
    print("| spacing [m] | nodes | median solve [s] | sweeps | T(A) [s] | error [s] | order |")
    print("|---|---|---|---|---|---|---|")
    for k, r in enumerate(rows):
        order = ""
        if k:
            order = f"{math.log(abs(rows[k - 1]['error_s']) / abs(r['error_s'])) / math.log(2):.2f}"
        print(f"| {r['spacing_m']:g} | {r['nodes']} | {r['median_s']:.2f} | {r['sweeps']} | {r['T_A']:.5f} | "
              f"{r['error_s']:+.5f} | {order} |")
    if args.json:
        args.json.write_text(json.dumps({"reference_t_f": reference, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
