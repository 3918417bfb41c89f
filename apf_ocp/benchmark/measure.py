"""Measure one record: a case x method x variant (x size), in this process or in fresh ones.

Every timed figure is a median over the repeats, with min and max (``*_median_s``,
``*_min_s``, ``*_max_s``); builds are timed apart from solves; untimed warm-ups
come first.  What each mode times:

- OCP in process: ``build`` (a fresh scenario, ``build_ocp`` and the seeding NLPs
  its first solve builds), ``cold`` (one start from the default guess,
  ``starts = 1``), ``default`` (the default solve, its search for the best optimum
  included), ``warm`` (a re-solve from the optimum with its multipliers);
- closed-loop methods in process: ``build`` (model and law set-up) and ``cold``
  (one whole run), the per-step median and max of the law;
- fresh: a new Python process per repeat; ``fresh_total`` is the build and the
  first solve (``starts = 1``, or one run), imports apart; peak memory is the
  child's peak resident set;
- codegen (pure C): the generated harness, its solve (OCP) or step times;
- peers: their own build and solve (rockit in fresh processes).
"""
from __future__ import annotations

import gc
import json
import math
import resource
import statistics
import subprocess
import sys
import time

from ..errors import caused_by_interrupt
from ..scenario.scenario_file import load_scenario

#: the fields of every record, in the order of results.csv
FIELDS = ("case", "method", "variant", "nodes", "horizon", "mode", "status", "t_f", "iterations",
          "build_s", "build_min_s", "build_max_s", "cold_median_s", "cold_min_s", "cold_max_s",
          "default_median_s", "default_min_s", "default_max_s", "warm_median_s", "warm_min_s", "warm_max_s",
          "fresh_total_median_s", "fresh_total_min_s", "fresh_total_max_s", "fresh_build_median_s",
          "fresh_solve_median_s", "per_step_median_s", "per_step_max_s", "per_iteration_s", "cold_iterations",
          "codegen_build_s", "peak_rss_mb",
          "repeats", "primary", "note", "error")
#: timing fields a baseline compares (medians)
MEDIANS = ("build_s", "cold_median_s", "default_median_s", "warm_median_s", "fresh_total_median_s",
           "per_step_median_s")


def stats(times, name: str) -> dict:
    if not times:
        return {}
    key = "build" if name == "build" else name
    median = statistics.median(times)
    return {("build_s" if name == "build" else f"{key}_median_s"): median, f"{key}_min_s": min(times),
            f"{key}_max_s": max(times)}


def _timed(fn, repeats):
    """Call ``fn`` ``repeats`` times; (last value, seconds of each call).  As timeit does,
    garbage is collected first and the collector is off while a call is timed: freeing
    an earlier NLP's CasADi graphs inside a timed solve would be timed with it."""
    times, value = [], None
    for _ in range(repeats):
        gc.collect()
        gc.disable()
        try:
            tic = time.perf_counter()
            value = fn()
            times.append(time.perf_counter() - tic)
        finally:
            gc.enable()
    return value, times


def overrides(case, variant, method, size) -> list:
    sets = list(case.set) + list(variant.set)
    if variant.backend == "c" and method in ("apf", "continuous", "hybrid"):
        sets.append(f"{method}.backend='c'")
        if method == "hybrid" and not any(s.startswith("hybrid.solver") for s in sets):
            sets.append("hybrid.solver='fatrop'")
    if size is not None:
        sets.append(f"ocp.nodes={size}" if method == "ocp" else f"hybrid.horizon={size}")
    return sets


def record_mode(variant, spec_mode: str) -> str:
    """How a variant's records run: "codegen" (the C harness), "fresh" or "in_process"."""
    if variant.codegen:
        return "codegen"
    if variant.peer:
        from .peers import PEERS
        return "fresh" if PEERS[variant.peer][1] or variant.mode == "fresh" else "in_process"
    return variant.mode or spec_mode


def peak_rss_mb() -> float:
    """This process's peak resident set [MB] (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(case, method, variant, size, repeats: int, warmups: int, mode: str) -> dict:
    """One record (a dict over FIELDS; missing figures are None)."""
    rec = dict.fromkeys(FIELDS)
    rec.update(case=case.name, method=method, variant=variant.name, mode=mode, repeats=repeats)
    if size is not None:
        rec["nodes" if method == "ocp" else "horizon"] = size
    sets = overrides(case, variant, method, size)
    try:
        if variant.peer:
            rec.update(_peer(case, variant, sets, repeats, warmups))
        elif variant.codegen:
            rec.update(_codegen(case, method, sets, repeats))
        elif mode == "fresh":
            rec.update(_fresh(case.scenario, sets, method, repeats, warmups))
        elif method == "ocp":
            rec.update(_ocp(case.scenario, sets, repeats, warmups))
        else:
            rec.update(_closed_loop(case.scenario, sets, method, repeats, warmups))
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a record that fails is kept, with its error; the run goes on
        if caused_by_interrupt(exc):  # Ctrl-C inside a CasADi call can come as a SystemError
            raise KeyboardInterrupt from exc
        rec["status"] = "error"
        rec["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"[:300]
    if rec.get("peak_rss_mb") is None:
        rec["peak_rss_mb"] = peak_rss_mb()
    return rec


def _status(success: bool) -> str:
    return "converged" if success else "not_converged"


def _ocp(path, sets, repeats, warmups) -> dict:
    from ..ocp import build_ocp, seed_build_s, solve_problem

    builds = []
    problem = None
    for _ in range(max(1, repeats)):  # a fresh scenario each time: nothing cached
        problem = build_ocp(load_scenario(path, sets))
        solve_problem(problem)  # builds the seeding NLPs (relaxed, coarse grid); their build counts, the solve not
        builds.append(problem.build_s + seed_build_s(problem))
    for _ in range(warmups):
        solve_problem(problem)
    (cold, cold_sols), t_cold = _timed(lambda: solve_problem(problem, starts=1), repeats)
    (best, sols), t_default = _timed(lambda: solve_problem(problem), repeats)
    warm_args = dict(w0=best.w, lam=(best.lam_w, best.lam_g), warm=True)
    solve_problem(problem, **warm_args)
    _, t_warm = _timed(lambda: solve_problem(problem, **warm_args), repeats)
    its = sum(s.iterations for s in cold_sols)
    out = {"status": _status(best.success), "t_f": best.t_f, "iterations": sum(s.iterations for s in sols),
           "primary": "default_median_s", "per_iteration_s": statistics.median(t_cold) / max(1, its),
           "cold_iterations": its,
           "note": f"{problem.settings.solver}, {problem.settings.discretization}, N = {problem.nodes}"}
    for name, t in (("build", builds), ("cold", t_cold), ("default", t_default), ("warm", t_warm)):
        out.update(stats(t, name))
    return out


def _closed_loop(path, sets, method, repeats, warmups) -> dict:
    from ..api import solve
    from ..sim.results import finished

    for _ in range(warmups):
        finished(solve(load_scenario(path, sets), method))
    results = [finished(solve(load_scenario(path, sets), method)) for _ in range(repeats)]  # Ctrl-C: no record
    r = results[-1]
    out = {"status": r.status, "t_f": r.t_f, "iterations": r.compute.iterations, "primary": "cold_median_s",
           "per_step_median_s": statistics.median(x.compute.per_step_median_s for x in results),
           "per_step_max_s": max(x.compute.per_step_max_s for x in results),
           "note": f"{r.compute.steps} steps"}
    out.update(stats([x.compute.build_s for x in results], "build"))
    out.update(stats([x.compute.solve_s for x in results], "cold"))
    return out


def _codegen(case, method, sets, repeats) -> dict:
    """The generated C harness (apf_ocp.codegen): build (generate + compile, reused on an
    equal hash), then the harness ``repeats`` times."""
    from .. import codegen
    from ..codegen.backend import cache_dir, export_hash

    sc = load_scenario(case.scenario, sets)
    settings = codegen.CodegenSettings(solver=sc.hybrid.solver if method == "hybrid" and sc.hybrid.solver != "ipopt"
                                       else "fatrop")
    folder = cache_dir() / f"bench-{method}-{export_hash(sc, method, settings)[:20]}"
    tic = time.perf_counter()
    m = codegen.generate(sc, method, folder, settings)
    codegen.build(m)
    build = time.perf_counter() - tic
    runs = []
    for _ in range(repeats):
        tic = time.perf_counter()
        runs.append((codegen.run_harness(m, repeat=repeats if method == "ocp" else 1), time.perf_counter() - tic))
    h = runs[-1][0]
    out = {"status": h["status"], "t_f": h["t_f"], "iterations": None, "codegen_build_s": build, "mode": "codegen",
           "note": f"generated C ({m.settings['solver'] if method in ('hybrid', 'ocp') else 'law'}), "
                   f"{'reused' if m.reused else 'built'} export, {sum(m.files.values()) / 1e3:.0f} kB of C"}
    if method == "ocp":
        solves = [r["plan"]["solve_us"] * 1e-6 for r, _ in runs]
        out.update(stats(solves, "cold"), primary="cold_median_s", t_f=h["plan"]["t_f"],
                   status="converged" if h["plan"]["ok"] else "not_converged")
    else:
        out.update(stats([w for _, w in runs], "cold"), primary="cold_median_s",
                   per_step_median_s=statistics.median(r["step_median_us"] for r, _ in runs) * 1e-6,
                   per_step_max_s=max(r["step_max_us"] for r, _ in runs) * 1e-6)
        if method == "hybrid":
            out["note"] += f"; update median {statistics.median(r['update_median_us'] for r, _ in runs):.0f} us"
    return out


def _run_child(payload: dict, timeout: float = 900.0) -> dict:
    from .fresh import CHILD
    proc = subprocess.run([sys.executable, "-c", CHILD, json.dumps(payload)], capture_output=True, text=True,
                          timeout=timeout)
    lines = [x for x in proc.stdout.strip().splitlines() if x.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["failed"])[-1]
        raise RuntimeError(f"fresh process failed: {tail}")
    return json.loads(lines[-1])


def _fresh(path, sets, method, repeats, warmups) -> dict:
    payload = {"scenario": path, "set": sets, "method": method}
    for _ in range(warmups):  # the OS file cache, compiled .pyc files
        _run_child(payload)
    runs = [_run_child(payload) for _ in range(repeats)]
    r = runs[-1]
    out = {"status": r["status"], "t_f": r["t_f"], "iterations": r["iterations"], "primary": "fresh_total_median_s",
           "peak_rss_mb": max(x["peak_rss_mb"] for x in runs),
           "fresh_build_median_s": statistics.median(x["build_s"] for x in runs),
           "fresh_solve_median_s": statistics.median(x["solve_s"] for x in runs),
           "note": f"first solve in a fresh process (imports apart: {statistics.median(x['import_s'] for x in runs):.2f} s)"}
    out.update(stats([x["total_s"] for x in runs], "fresh_total"))
    return out


def _peer(case, variant, sets, repeats, warmups) -> dict:
    from .peers import PEERS
    fn, fresh = PEERS[variant.peer]
    if fresh or variant.mode == "fresh":
        payload = {"scenario": case.scenario, "set": sets, "peer": variant.peer}
        runs = [_run_child(payload) for _ in range(repeats)]
        r = runs[-1]
        out = {"status": r["status"], "t_f": r["t_f"], "iterations": r["iterations"] or None, "mode": "fresh",
               "primary": "fresh_total_median_s", "peak_rss_mb": max(x["peak_rss_mb"] for x in runs),
               "fresh_build_median_s": statistics.median(x["build_s"] for x in runs),
               "fresh_solve_median_s": statistics.median(x["solve_s"] for x in runs), "note": r.get("note", "")}
        out.update(stats([x["total_s"] for x in runs], "fresh_total"))
        return out
    sc = load_scenario(case.scenario, sets)
    runs = [fn(sc) for _ in range(repeats)]
    r = runs[-1]
    out = {"mode": "in_process", "status": _status(r["success"]), "t_f": r["t_f"], "iterations": r["iterations"] or None,
           "primary": "default_median_s", "note": r.get("note", "")}
    if any(x["build_s"] for x in runs):  # SLSQP has nothing to build
        out.update(stats([x["build_s"] for x in runs], "build"))
    out.update(stats([x["solve_s"] for x in runs], "default"))
    return out


def primary_time(rec: dict) -> float | None:
    """The record's headline time [s] (the field named by ``primary``)."""
    key = rec.get("primary")
    value = rec.get(key) if key else None
    return value if isinstance(value, (int, float)) and math.isfinite(value) else None
