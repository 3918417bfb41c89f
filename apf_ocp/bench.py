"""Benchmarks: repeated runs, medians, build time apart from solve time.

``apf-ocp bench`` runs :func:`run_suite`; ``benchmarks/ocp_vs_thesis.py`` adds
the peers (the thesis's SLSQP method, rockit).  Timing belongs here, never in
unit tests: machines are shared and noisy, so every figure is a median over
repeats and says how many.
"""
from __future__ import annotations

import statistics

import numpy as np

from .resources import problem_path
from .timing import timed


def bench_ocp(scenario, repeats: int = 5) -> dict:
    """Build, one cold solve from the default guess (starts = 1), the default solve
    (its search for the best optimum included) and a warm start from the optimum."""
    from .ocp import build_ocp, seed_build_s, solve_problem
    problem, build = timed(lambda: build_ocp(scenario), 1)
    solve_problem(problem, starts=1)  # builds the seeding NLP once, outside the timings
    (single, _), t_single = timed(lambda: solve_problem(problem, starts=1), repeats)
    (best, sols), t_default = timed(lambda: solve_problem(problem), repeats)
    warm_args = dict(w0=best.w, lam=(best.lam_w, best.lam_g), warm=True)
    solve_problem(problem, **warm_args)
    (warm, _), t_warm = timed(lambda: solve_problem(problem, **warm_args), repeats)
    return {"nodes": problem.nodes, "solver": problem.settings.solver,
            "discretization": problem.settings.discretization,
            "build_s": build["median_s"] + seed_build_s(problem),
            "single_start": {"t_f": single.t_f, "success": single.success, **t_single},
            "default": {"t_f": best.t_f, "success": best.success, "solves": len(sols), **t_default},
            "warm": {"t_f": warm.t_f, "iterations": warm.iterations, **t_warm}}


def bench_method(scenario, method: str, repeats: int = 3) -> dict:
    """Per-step compute (median and max over a run), run and build time, for a
    closed-loop method ("apf", "continuous", ...)."""
    from .api import solve
    results = [solve(scenario, method) for _ in range(repeats)]
    return {"per_step_median_s": statistics.median(r.compute.per_step_median_s for r in results),
            "per_step_max_s": max(r.compute.per_step_max_s for r in results), "steps": results[-1].compute.steps,
            "solve_s": statistics.median(r.compute.solve_s for r in results),
            "build_s": statistics.median(r.compute.build_s for r in results), "repeats": repeats,
            "status": results[-1].status}


def bench_fitting(scenario, reference, n_values=(3, 5), repeats: int = 1) -> dict:
    """Pseudo-obstacle fitting (Table 3.5) time, build apart, for fixed and free y."""
    from .fitting import fit_pseudo_obstacles
    out = {}
    for n in n_values:
        for free_y in (False, True):
            fits = [fit_pseudo_obstacles(scenario, reference.trajectory["x"], reference.trajectory["y"], n=n,
                                         free_y=free_y) for _ in range(repeats)]
            out[f"n{n}_{'free' if free_y else 'fixed'}_y"] = {
                "build_s": statistics.median(f.build_s for f in fits),
                "solve_s": statistics.median(f.solve_s for f in fits), "iterations": fits[-1].iterations,
                "status": fits[-1].status, "cost": fits[-1].cost, "initial_cost": fits[-1].initial_cost,
                "repeats": repeats}
    return out


def scaling(scenario, nodes=(25, 50, 100, 200, 400), repeats: int = 3) -> dict:
    """Solve time (starts = 1) against nodes, and the log-log slope (1 = linear)."""
    from .ocp import build_ocp, solve_problem
    rows = []
    for n in nodes:
        problem = build_ocp(scenario, nodes=n)
        solve_problem(problem, starts=1)
        (sol, sols), t = timed(lambda: solve_problem(problem, starts=1), repeats)
        its = sum(s.iterations for s in sols)  # the relaxed seed's and the polish's
        rows.append({"nodes": n, "t_f": sol.t_f, "success": sol.success, "solve_s": t["median_s"],
                     "iterations": its, "build_s": problem.build_s})
    x = np.log([r["nodes"] for r in rows])
    slope = float(np.polyfit(x, np.log([r["solve_s"] for r in rows]), 1)[0])
    per_it = float(np.polyfit(x, np.log([r["solve_s"] / max(1, r["iterations"]) for r in rows]), 1)[0])
    return {"rows": rows, "loglog_slope": slope, "loglog_slope_per_iteration": per_it}


def run_suite(quick: bool = False, log=print) -> dict:
    """Our own timings on the thesis cases (no peers): the OCP (full model and the
    thesis discretization) and the APF."""
    from .scenario_file import load_scenario
    repeats = 3 if quick else 7
    sail = problem_path("thesis/sailboat_table_3_1.toml")
    out = {"repeats": repeats}
    log("bench: OCP, Table 3.1, full model")
    out["ocp_full"] = bench_ocp(load_scenario(sail), repeats)
    log("bench: OCP, Table 3.1, thesis discretization")
    out["ocp_thesis"] = bench_ocp(load_scenario(sail, ["ocp.discretization=thesis"]), repeats)
    log("bench: APF, sailboat and motorboat; continuous control")
    motor = problem_path("thesis/motorboat.toml")
    out["apf_sailboat"] = bench_method(load_scenario(sail), "apf", repeats)
    out["apf_motorboat"] = bench_method(load_scenario(motor), "apf", repeats)
    out["continuous_motorboat"] = bench_method(load_scenario(motor), "continuous", repeats)
    log("bench: pseudo-obstacle fitting (Table 3.5)")
    from .api import solve
    sc = load_scenario(sail)
    out["fitting"] = bench_fitting(sc, solve(sc, "ocp"), n_values=(3,) if quick else (3, 5))
    if not quick:
        log("bench: OCP scaling with nodes")
        out["ocp_scaling"] = scaling(load_scenario(sail))
    return out


def format_suite(out: dict) -> str:
    lines = [f"medians over {out['repeats']} repeats"]
    for key in ("ocp_full", "ocp_thesis"):
        r = out[key]
        lines.append(f"{key}: N={r['nodes']} build {r['build_s'] * 1e3:.1f} ms | single start "
                     f"{r['single_start']['median_s'] * 1e3:.1f} ms (t_f {r['single_start']['t_f']:.4f}) | default "
                     f"{r['default']['median_s'] * 1e3:.1f} ms (t_f {r['default']['t_f']:.4f}) | warm "
                     f"{r['warm']['median_s'] * 1e3:.1f} ms ({r['warm']['iterations']} it)")
    for key in ("apf_sailboat", "apf_motorboat", "continuous_motorboat"):
        r = out[key]
        lines.append(f"{key}: per step median {r['per_step_median_s'] * 1e6:.0f} us, max "
                     f"{r['per_step_max_s'] * 1e6:.0f} us over {r['steps']} steps; run {r['solve_s'] * 1e3:.1f} ms")
    for key, r in out.get("fitting", {}).items():
        lines.append(f"fitting {key}: build {r['build_s']:.2f} s, solve {r['solve_s']:.2f} s ({r['iterations']} it, "
                     f"{r['status']}), cost {r['initial_cost']:.0f} -> {r['cost']:.0f}")
    if "ocp_scaling" in out:
        lines.append(format_scaling(out["ocp_scaling"]))
    return "\n".join(lines)


def format_scaling(sc: dict) -> str:
    return ("scaling: " + ", ".join(f"N={r['nodes']}: {r['solve_s'] * 1e3:.0f} ms ({r['iterations']} it)"
                                    for r in sc["rows"])
            + f"; log-log slope {sc['loglog_slope']:.2f} (per iteration {sc['loglog_slope_per_iteration']:.2f})")
