"""Issue 3's speed study, in one process run, on the Table 3.1 crossing at N nodes:

1. the thesis's own method (Listings B.4-B.6: SQP, single shooting, finite
   differences), ported to scipy's SLSQP (thesis_port.py);
2. ours: one cold solve from the default guess (starts = 1), the default solve
   (search for the best optimum included), and a warm start; on the full model
   and on the thesis's discretization;
3. rockit (MultipleShooting, IPOPT) against our first solve, each in a fresh
   process, build included (rockit_peer.py, ours_fresh.py);
4. solve time against nodes, 25 to 400.

Usage: python benchmarks/ocp_vs_thesis.py [--quick] [--json OUT]
Needs scipy (the port) and rockit-meco (the peer); each part is skipped with a
note when its package is missing.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def fresh(script, nodes, repeats):
    runs = []
    for _ in range(repeats):
        proc = subprocess.run([sys.executable, os.path.join(HERE, script), str(nodes)], capture_output=True,
                              text=True, timeout=600)
        if proc.returncode != 0:
            return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"}
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    out = {k: statistics.median(r[k] for r in runs) for k in ("build_s", "solve_s", "total_s")}
    out.update(t_f=runs[-1]["t_f"], success=runs[-1]["success"], repeats=repeats)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", metavar="OUT")
    ap.add_argument("--nodes", type=int, default=30)
    args = ap.parse_args(argv)
    from apf_ocp.bench import bench_ocp, scaling
    from apf_ocp.resources import problem_path
    from apf_ocp.scenario_file import load_scenario

    repeats = 3 if args.quick else 7
    path = problem_path("thesis/sailboat_table_3_1.toml")
    n = [f"ocp.nodes={args.nodes}"]
    out = {"nodes": args.nodes, "repeats": repeats}
    print("ours, full model ...", file=sys.stderr)
    out["ours_full"] = bench_ocp(load_scenario(path, n), repeats)
    print("ours, thesis discretization ...", file=sys.stderr)
    out["ours_thesis"] = bench_ocp(load_scenario(path, n + ["ocp.discretization=thesis"]), repeats)
    try:
        from thesis_port import solve_thesis_port
        print("thesis port (SLSQP, finite differences) ...", file=sys.stderr)
        runs = [solve_thesis_port(N=args.nodes) for _ in range(1 if args.quick else 3)]
        port = {"t_f": runs[-1]["t_f"], "success": runs[-1]["success"], "nit": runs[-1]["nit"],
                "median_s": statistics.median(r["solve_s"] for r in runs), "repeats": len(runs)}
        out["thesis_port"] = port
        ratios = {}
        for key in ("ours_full", "ours_thesis"):
            r = out[key]
            ratios[key] = {"single_start_speedup": port["median_s"] / r["single_start"]["median_s"],
                           "default_speedup": port["median_s"] / r["default"]["median_s"],
                           "t_f_minus_port": r["default"]["t_f"] - port["t_f"]}
        out["ratios_vs_port"] = ratios
    except ImportError as exc:
        out["thesis_port"] = {"skipped": str(exc)}
    try:
        import rockit  # noqa: F401
        print("rockit vs ours, fresh processes ...", file=sys.stderr)
        peer = fresh("rockit_peer.py", args.nodes, 3 if args.quick else 5)
        ours = fresh("ours_fresh.py", args.nodes, 3 if args.quick else 5)
        out["rockit"] = peer
        out["ours_fresh"] = ours
        if "total_s" in peer and "total_s" in ours:
            out["rockit_speedup_total"] = peer["total_s"] / ours["total_s"]
    except ImportError as exc:
        out["rockit"] = {"skipped": str(exc)}
    if not args.quick:
        print("scaling with nodes ...", file=sys.stderr)
        out["scaling"] = scaling(load_scenario(path))
    if args.json:
        from apf_ocp.results import write_text_atomic
        write_text_atomic(args.json, json.dumps(out, indent=1) + "\n")
    print(summary(out))


def summary(out):
    lines = [f"Table 3.1 crossing, N = {out['nodes']}, medians over {out['repeats']} repeats"]
    port = out.get("thesis_port", {})
    if "median_s" in port:
        lines.append(f"thesis port (SLSQP, FD): {port['median_s']:.3f} s, t_f {port['t_f']:.4f} ({port['nit']} it)")
    for key in ("ours_full", "ours_thesis"):
        r = out[key]
        line = (f"{key}: build {r['build_s'] * 1e3:.0f} ms; single start {r['single_start']['median_s'] * 1e3:.1f} ms "
                f"(t_f {r['single_start']['t_f']:.4f}); default {r['default']['median_s'] * 1e3:.1f} ms "
                f"(t_f {r['default']['t_f']:.4f}); warm {r['warm']['median_s'] * 1e3:.1f} ms")
        if "ratios_vs_port" in out:
            q = out["ratios_vs_port"][key]
            line += (f" | vs port: single x{q['single_start_speedup']:.0f}, default x{q['default_speedup']:.0f}, "
                     f"t_f {q['t_f_minus_port']:+.4f} s")
        lines.append(line)
    if "rockit_speedup_total" in out:
        r, o = out["rockit"], out["ours_fresh"]
        lines.append(f"fresh process, build included: rockit {r['total_s']:.3f} s (t_f {r['t_f']:.4f}), ours "
                     f"{o['total_s']:.3f} s (t_f {o['t_f']:.4f}): x{out['rockit_speedup_total']:.1f}")
    if "scaling" in out:
        from apf_ocp.bench import format_scaling
        lines.append(format_scaling(out["scaling"]))
    return "\n".join(lines)


if __name__ == "__main__":
    main()
