"""Generated C against Python, measured in one run (issue 10's speed figures).

    python benchmarks/codegen_speed.py [--repeats 7] [--json OUT]

- the hybrid's RH update (motorboat, U_max = 5): the C harness's median update
  against the Python law's (IPOPT, the default, and fatrop), and fatrop's C
  loaded back into Python (``hybrid.backend = "c"``);
- the APF step: the C harness's median step against the Python loop's;
- the minimum-time OCP (N = 30): the C plan (fatrop, generated) against IPOPT in
  Python from the same start, at the same t_f; motorboat and the Table 3.1 sailboat;
- the build: generation and compile time, and the size of the C;
- the time-to-go hybrid with the real-time iteration (``hybrid.terminal = "time_to_go"``,
  ``hybrid.scheme = "rti"``; issue 24) on the Table 3.1 sailboat at U_max = 5 and the motorboat with
  an island (problems/examples/island.toml): the C harness's update (with the next update's RTI
  preparation) and feedback (measurement to controls) against the Python law's update and feedback
  (fatrop for the full solves in both) and today's C update (APF terminal, full fatrop solve), with
  t_f and status of each.  ``--only default_hybrid`` runs this part alone.

Every time is a median over ``--repeats`` runs (each run's own median where a run
has many steps).  Build is timed apart from solving.
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

import apf_ocp
from apf_ocp import codegen
from apf_ocp.codegen.exports import default_guess
from apf_ocp.ocp import build_ocp

ROOT = Path(__file__).resolve().parents[1]
MOTORBOAT = ROOT / "problems" / "thesis" / "motorboat.toml"
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"


def export(scenario, method, folder, **settings):
    tic = time.perf_counter()
    m = codegen.generate(scenario, method, folder, codegen.CodegenSettings(**settings))
    gen = time.perf_counter() - tic
    tic = time.perf_counter()
    codegen.build(m)
    return m, {"generate_s": gen, "build_s": time.perf_counter() - tic,
               "law_c_bytes": m.files[f"{m.name}_law.c"]}


def med(values):
    return float(statistics.median(values))


def hybrid(tmp, repeats):
    sc = apf_ocp.load_scenario(MOTORBOAT, ["hybrid.solver='fatrop'"])
    m, build = export(sc, "hybrid", tmp / "hybrid")
    c = [codegen.run_harness(m) for _ in range(repeats)]
    out = {"build": build, "c_update_median_us": med([r["update_median_us"] for r in c]),
           "c_update_max_us": max(r["update_max_us"] for r in c), "c_t_f": c[0]["t_f"],
           "c_fallbacks": c[0]["fallbacks"], "updates": c[0]["updates"]}
    for label, solver, backend in (("python_ipopt", "ipopt", "casadi"), ("python_fatrop", "fatrop", "casadi"),
                                   ("python_c_backend", "fatrop", "c")):
        runs = [apf_ocp.solve(sc, "hybrid", solver=solver, backend=backend) for _ in range(repeats)]
        out[f"{label}_update_median_us"] = med([1e6 * r.compute.per_step_median_s for r in runs])
        out[f"{label}_t_f"] = runs[0].t_f
    out["ratio_vs_python_ipopt"] = out["python_ipopt_update_median_us"] / out["c_update_median_us"]
    out["ratio_vs_python_fatrop"] = out["python_fatrop_update_median_us"] / out["c_update_median_us"]
    return out


def apf(tmp, repeats):
    sc = apf_ocp.load_scenario(MOTORBOAT)
    m, build = export(sc, "apf", tmp / "apf")
    c = [codegen.run_harness(m) for _ in range(repeats)]
    py = [apf_ocp.solve(sc, "apf") for _ in range(repeats)]
    # the Python step: the law's call (one Function call) plus the loop's plant step, as timed by simulate
    out = {"build": build, "c_step_median_us": med([r["step_median_us"] for r in c]),
           "python_law_median_us": med([1e6 * r.compute.per_step_median_s for r in py]),
           "python_loop_step_median_us": med([1e6 * r.compute.solve_s / r.compute.steps for r in py]),
           "c_t_f": c[0]["t_f"], "python_t_f": py[0].t_f}
    fn = apf_ocp.guidance.apf.APFGuidance(apf_ocp.compile_model(sc)).function
    x, mem = np.array([100.0, 50.0, 0.5, 0.5]), apf_ocp.guidance.apf.initial_memory()
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        for _ in range(2000):
            fn(x, mem)
        times.append((time.perf_counter() - tic) / 2000)
    out["python_function_call_us"] = 1e6 * med(times)
    out["ratio_vs_python_law"] = out["python_law_median_us"] / out["c_step_median_us"]
    return out


def ocp(tmp, repeats, path, label):
    sc = apf_ocp.load_scenario(path)
    m, build = export(sc, "ocp", tmp / f"ocp-{label}")
    c = codegen.run_harness(m, repeat=repeats)
    problem = build_ocp(sc)                            # SX, IPOPT: Python's default NLP
    guess_label, w0 = default_guess(problem)
    p = problem.parameters()
    sols = [problem.nlp.solve(p, w0) for _ in range(repeats)]
    out = {"build": build, "guess": guess_label, "c_solve_median_us": c["plan"]["solve_us"],
           "c_t_f": c["plan"]["t_f"], "c_ok": c["plan"]["ok"],
           "python_ipopt_solve_median_us": 1e6 * med([s.solve_s for s in sols]),
           "python_ipopt_t_f": sols[0].t_f, "python_ipopt_iterations": sols[0].iterations}
    out["t_f_difference"] = abs(out["c_t_f"] - out["python_ipopt_t_f"])
    out["ratio_vs_python_ipopt"] = out["python_ipopt_solve_median_us"] / out["c_solve_median_us"]
    return out


DEFAULT_HYBRID = ["hybrid.terminal='time_to_go'", "hybrid.scheme='rti'", "hybrid.solver='fatrop'"]
#: the hybrid C exported before issue 24: the APF terminal, a full fatrop solve every update, no rate limit
TODAY_HYBRID = ["hybrid.terminal='apf'", "hybrid.scheme='full'", "hybrid.rate_limit=0", "hybrid.solver='fatrop'"]
ISLAND = ROOT / "problems" / "examples" / "island.toml"
#: the counters compared between C and Python
COUNTERS = ("rti_steps", "rti_fallbacks", "rti_held", "capture_updates", "capture_rti_steps", "capture_rti_fallbacks",
            "capture_failures", "capture_rescues", "cold_retries", "fallbacks")


def default_hybrid(tmp, repeats, path, sets, label):
    """The time-to-go RTI hybrid in C against Python and against today's C update (module docstring)."""
    sc = apf_ocp.load_scenario(path, sets + DEFAULT_HYBRID)
    m, build = export(sc, "hybrid", tmp / f"default-{label}")
    c = [codegen.run_harness(m) for _ in range(repeats)]
    runs = [apf_ocp.solve(sc, "hybrid") for _ in range(repeats)]
    today = apf_ocp.load_scenario(path, sets + TODAY_HYBRID)
    m_today, _ = export(today, "hybrid", tmp / f"today-{label}")
    c_today = [codegen.run_harness(m_today) for _ in range(repeats)]
    first = c[0]
    return {"build": build, "c_status": first["status"], "c_t_f": first["t_f"], "updates": first["updates"],
            "c_update_median_us": med([r["update_median_us"] for r in c]), "c_update_max_us": max(r["update_max_us"] for r in c),
            "c_update_max_us_median": med([r["update_max_us"] for r in c]),
            "c_feedback_median_us": med([r["feedback_median_us"] for r in c]),
            "c_feedback_max_us_median": med([r["feedback_max_us"] for r in c]),
            "c_update_max_after_first_us_median": med([r["update_max_after_first_us"] for r in c]),
            "c_counters": {k: first["counters"][k] for k in COUNTERS},
            "python_status": runs[0].status, "python_t_f": runs[0].t_f,
            "python_counters": {k: runs[0].counters.get("fallback_steps" if k == "fallbacks" else k) for k in COUNTERS},
            "t_f_difference": abs(first["t_f"] - runs[0].t_f),
            "python_update_median_us": med([1e6 * r.compute.per_step_median_s for r in runs]),
            "python_feedback_median_us": med([1e6 * r.extra["feedback_median_s"] for r in runs]),
            "today_c_status": c_today[0]["status"], "today_c_t_f": c_today[0]["t_f"],
            "today_c_update_median_us": med([r["update_median_us"] for r in c_today]),
            "today_c_update_max_us_median": med([r["update_max_us"] for r in c_today])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", default=None)
    ap.add_argument("--only", choices=("default_hybrid",), default=None, help="run one part only")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        out = {"environment": {"python": sys.version.split()[0], "casadi": ca.__version__,
                               "machine": platform.machine(), "processor": platform.processor()},
               "repeats": args.repeats}
        if args.only is None:
            out.update({"hybrid_motorboat_u5": hybrid(tmp, args.repeats), "apf_motorboat": apf(tmp, args.repeats),
                        "ocp_motorboat": ocp(tmp, args.repeats, MOTORBOAT, "motorboat"),
                        "ocp_sailboat_table_3_1": ocp(tmp, args.repeats, SAILBOAT, "sailboat")})
        out["default_hybrid_sailboat_u5"] = default_hybrid(tmp, args.repeats, SAILBOAT, ["stream.u_max=5"], "sailboat")
        out["default_hybrid_island"] = default_hybrid(tmp, args.repeats, ISLAND, [], "island")
    text = json.dumps(out, indent=1)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
