"""Sweep throughput with 1 and 2 Dask workers on the robustness study (issue 14).

    python benchmarks/sweep_throughput.py [--draws 100] [--workers 1 2] [--json OUT]

Each worker count runs the whole study (``--draws`` of its draws, 5 method variants
each) into a fresh folder with ``--executor local``, so both runs do the same cases;
the time is from the first submission to the last record, after the workers have
imported the package (``run_sweep``'s ``throughput``).  The ratio of throughputs is
measured in one run of this script, and the two runs' records are checked equal.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
from pathlib import Path

from apf_ocp.sweep import load_study, read_records, run_sweep

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "problems" / "studies" / "robustness.toml"
VALUES = ("status", "t_f", "x_distance_from_goal", "final_speed", "counters", "error")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    study = load_study(STUDY)
    study.random = dict(study.random, draws=args.draws)
    runs, values = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.workers:
            out = os.path.join(tmp, f"w{n}")
            s = run_sweep(study, out, executor="local", workers=n, quiet=True)
            runs[n] = {k: s[k] for k in ("ran", "wall_s", "throughput", "errors", "workers")}
            values[n] = {cid: {k: r.get(k) for k in VALUES} for cid, r in read_records(out).items()}
            print(f"{n} worker(s): {s['ran']} cases in {s['wall_s']:.1f} s = {s['throughput']:.2f} cases/s "
                  f"({s['errors']} errors)", flush=True)
    first = args.workers[0]
    for n in args.workers[1:]:
        ratio = runs[n]["throughput"] / runs[first]["throughput"]
        same = values[n] == values[first]
        print(f"throughput {n} / {first} workers: {ratio:.2f}x; records equal: {same}")
        runs[n]["ratio_to_first"] = ratio
        runs[n]["records_equal"] = same
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": platform.platform(), "cpus": os.cpu_count(),
                                               "draws": args.draws, "runs": runs}, indent=1) + "\n")


if __name__ == "__main__":
    main()
