"""What the time-to-go field costs, and how its error falls with the grid (issue 13).

    python benchmarks/time_to_go_speed.py [--repeats 3] [--json OUT] [--targets-only]

The Table 3.1 stream (Eq. 3.1-3.4) with a heading boat at 15 m/s, start A = (80, 0),
goal B = (120, 200), the river between its banks over x in [0, 300] m.  For each grid
spacing: the median solve time over ``--repeats`` runs (one process, after one
untimed warm-up), the sweeps, T(A), and its error against the minimum-time OCP at
N = 200 (the reference; its own discretization error is far below the grid's).

Then the two targets of issue 24 (part 4), each at the default resolution
(apf_ocp/zermelo/grid.py), with the sweeps in the compiled kernel and in NumPy
(``APF_OCP_HJB_KERNEL=numpy``; the kernel's first-use compile timed apart, into an empty
cache folder), medians over ``--repeats`` runs after one untimed warm-up,
the grid's build (the current and the obstacle cost on the nodes) timed apart from the HJB
solve (``info["solve_s"]``):

- the Table 3.1 field itself (the sailboat, problems/thesis/sailboat_table_3_1.toml);
- Betts's Zermelo problem: current (-y, 0), speed 1 m/s, goal (0, 0), start (3.5, -1.8),
  exact minimum time 5.26493 s; its relative error at the default spacing h and at h/2.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import apf_ocp
from apf_ocp.zermelo import kernel
from apf_ocp.zermelo.field import time_to_go
from apf_ocp.world.vehicles import HeadingBoat

ROOT = Path(__file__).resolve().parents[1]
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"
SPACINGS = (4.0, 2.0, 1.0)
BOUNDS = (0.0, 300.0, 0.0, 200.0)
#: Betts's Zermelo problem: its exact minimum time [s] from BETTS_START to the origin
BETTS_T = 5.26493
BETTS_START = (3.5, -1.8)


def betts_scenario():
    """Betts's Zermelo problem (current (-y, 0), a 1 m/s heading boat, goal at the origin), its
    grid allowed past the default node cap so that h/2 fits."""
    sc = apf_ocp.Scenario(name="betts", current=lambda x, y: (-y, 0.0 * x), vehicle=HeadingBoat(speed=1.0),
                          start=BETTS_START, goal=(0.0, 0.0), mission=apf_ocp.Mission(finish="goal"))
    return sc.replace(time_to_go=apf_ocp.TimeToGoSettings(max_cells=1_000_000))


def timed(scenario, repeats, resolution=None):
    """(the last TimeToGo, median total [s], median solve [s], median build [s]) over ``repeats`` runs."""
    total, solve = [], []
    ttg = None
    for _ in range(repeats):
        tic = time.perf_counter()
        ttg = time_to_go(scenario, resolution=resolution)
        total.append(time.perf_counter() - tic)
        solve.append(ttg.info["solve_s"])
    build = [t - s for t, s in zip(total, solve)]
    return ttg, statistics.median(total), statistics.median(solve), statistics.median(build)


def compile_seconds():
    """The kernel's first-use build [s]: compiled into an empty cache folder, then loaded."""
    previous = os.environ.get("APF_OCP_CACHE")
    with tempfile.TemporaryDirectory() as folder:
        os.environ["APF_OCP_CACHE"] = folder
        try:
            tic = time.perf_counter()
            library = kernel.load()
            seconds = time.perf_counter() - tic
        finally:
            if previous is None:
                del os.environ["APF_OCP_CACHE"]
            else:
                os.environ["APF_OCP_CACHE"] = previous
    return seconds if library is not None else None


def targets_on(repeats):
    """The issue 24 figures on the path ``APF_OCP_HJB_KERNEL`` picks: the Table 3.1 field and Betts at
    the default resolution (and Betts at h/2)."""
    sail = apf_ocp.load_scenario(SAILBOAT)
    time_to_go(sail)  # warm-up (and the kernel's build, if not cached)
    ttg, total, solve, build = timed(sail, repeats)
    out = {"table_3_1": {"spacing_m": ttg.resolution, "nodes": int(ttg.values.size), "median_total_s": total,
                         "median_solve_s": solve, "median_build_s": build, "sweeps": ttg.info["sweeps"],
                         "kernel": ttg.info["kernel"]}}
    betts = betts_scenario()
    h = time_to_go(betts).resolution  # warm-up, and the default spacing
    for name, res, n in (("betts", None, repeats), ("betts_half", 0.5 * h, 1)):
        ttg, total, solve, build = timed(betts, n, res)
        T = ttg(*BETTS_START)
        out[name] = {"spacing_m": ttg.resolution, "nodes": int(ttg.values.size), "median_total_s": total,
                     "median_solve_s": solve, "median_build_s": build, "sweeps": ttg.info["sweeps"],
                     "kernel": ttg.info["kernel"], "T_s": T, "relative_error": (T - BETTS_T) / BETTS_T}
    return out


def targets(repeats):
    """The issue 24 figures, compiled kernel and NumPy sweeps (``APF_OCP_HJB_KERNEL``), and the
    kernel's first-use compile time."""
    previous = os.environ.get(kernel.ENV)
    out = {"compile_s": compile_seconds()}
    try:
        for path in ("auto", "numpy"):
            os.environ[kernel.ENV] = path
            out["compiled" if path == "auto" else "numpy"] = targets_on(repeats)
    finally:
        if previous is None:
            os.environ.pop(kernel.ENV, None)
        else:
            os.environ[kernel.ENV] = previous
    compile_s = "no compiler" if out["compile_s"] is None else f"{out['compile_s']:.2f} s"
    print(f"first-use compile of the kernel (cc {' '.join(kernel.FLAGS)}): {compile_s}")
    print("| case | sweeps in | spacing [m] | nodes | median solve [s] | median build [s] | sweeps | T [s] | error |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in ("compiled", "numpy"):
        for name, r in out[path].items():
            err = f"{100 * r['relative_error']:+.4f}%" if "T_s" in r else ""
            T = f"{r['T_s']:.5f}" if "T_s" in r else ""
            print(f"| {name} | {r['kernel']} | {r['spacing_m']:.4g} | {r['nodes']} | {r['median_solve_s']:.3f} | "
                  f"{r['median_build_s']:.3f} | {r['sweeps']} | {T} | {err} |")
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--targets-only", action="store_true", help="only the issue 24 figures (Table 3.1, Betts)")
    args = parser.parse_args(argv)
    if args.targets_only:
        issue_24 = targets(args.repeats)
        if args.json:
            args.json.write_text(json.dumps({"targets": issue_24}, indent=1))
        return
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
    issue_24 = targets(args.repeats)
    if args.json:
        args.json.write_text(json.dumps({"reference_t_f": reference, "rows": rows, "targets": issue_24}, indent=1))


if __name__ == "__main__":
    main()
