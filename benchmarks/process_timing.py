"""The whole process, as a user feels it: ``apf-ocp solve FILE --method ocp`` against a rockit
process solving the same OCP (issue 25).

    python benchmarks/process_timing.py [--repeats 5] [--nodes 30] [--scenario FILE] [--json OUT]

Each repeat starts, in turn and alternated (so that a load change hits both alike):

- ``python -m apf_ocp solve FILE --method ocp --set ocp.nodes=N --quiet --json TMP`` with an
  empty cache folder (``APF_OCP_CACHE`` a new temporary folder: nothing compiled or solved
  before);
- the same with a warm cache (a folder a first, untimed run filled);
- ``python benchmarks/rockit_sailboat.py FILE N`` (rockit, CasADi and NumPy only).

Each is timed from the start of the process to its exit (wall clock, ``time.perf_counter``
around ``subprocess.run``), imports, file reading, build, solve and exit included.  Printed:
the medians and the ratios of the medians, the machine's load average before and after, and
the t_f of each (they must agree to 1e-5 s, or the comparison is void).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"
ROCKIT = Path(__file__).resolve().parent / "rockit_sailboat.py"


def timed(cmd, env) -> tuple[float, str]:
    """(seconds from start to exit, stdout) of one process; a failure stops the benchmark."""
    tic = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - tic
    if done.returncode not in (0,):
        raise SystemExit(f"{' '.join(map(str, cmd))} exited {done.returncode}:\n{done.stderr[-2000:]}")
    return wall, done.stdout


def ours(scenario, nodes, cache, out) -> list:
    return [sys.executable, "-m", "apf_ocp", "solve", str(scenario), "--method", "ocp", "--set",
            f"ocp.nodes={nodes}", "--quiet", "--json", str(out)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--nodes", type=int, default=30)
    parser.add_argument("--scenario", default=str(SAILBOAT))
    parser.add_argument("--json", help="write the measurements here")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    times = {"empty": [], "warm": [], "rockit": []}
    t_f = {}
    with tempfile.TemporaryDirectory(prefix="apf-process-") as folder:
        folder = Path(folder)
        warm = folder / "warm"
        env = dict(os.environ, APF_OCP_CACHE=str(warm))
        timed(ours(args.scenario, args.nodes, warm, folder / "first.json"), env)  # fills the warm cache
        for k in range(args.repeats):
            empty = folder / f"empty{k}"
            wall, _ = timed(ours(args.scenario, args.nodes, empty, folder / "empty.json"),
                            dict(os.environ, APF_OCP_CACHE=str(empty)))
            times["empty"].append(wall)
            wall, _ = timed(ours(args.scenario, args.nodes, warm, folder / "warm.json"), env)
            times["warm"].append(wall)
            wall, text = timed([sys.executable, str(ROCKIT), args.scenario, str(args.nodes)], dict(os.environ))
            times["rockit"].append(wall)
            t_f["rockit"] = json.loads(text.strip().splitlines()[-1])["t_f"]
        for name in ("empty", "warm"):
            t_f[name] = json.loads((folder / f"{name}.json").read_text())["t_f"]
    med = {k: statistics.median(v) for k, v in times.items()}
    report = {"scenario": args.scenario, "nodes": args.nodes, "repeats": args.repeats, "times_s": times,
              "median_s": med, "ratio_empty": med["rockit"] / med["empty"], "ratio_warm": med["rockit"] / med["warm"],
              "t_f": t_f, "t_f_agree": max(abs(t_f["empty"] - t_f["rockit"]), abs(t_f["warm"] - t_f["rockit"])) <= 1e-5,
              "load_before": load_before, "load_after": os.getloadavg()}
    print(f"whole process, median of {args.repeats} alternated runs (N = {args.nodes}):")
    for name in ("empty", "warm", "rockit"):
        print(f"  {name:7s} {med[name]:.3f} s   t_f {t_f[name]:.6f} s   runs {', '.join(f'{t:.3f}' for t in times[name])}")
    print(f"  rockit / ours: {report['ratio_empty']:.2f}x (empty cache), {report['ratio_warm']:.2f}x (warm cache); "
          f"t_f agree to 1e-5: {report['t_f_agree']}; load {load_before[0]:.2f} -> {report['load_after'][0]:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
