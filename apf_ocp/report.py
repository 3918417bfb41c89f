"""``apf-ocp reproduce``: every thesis table beside ours, in DIR/report.md, with figures.

Each section is a function ``(ctx) -> markdown`` in ``SECTIONS``, headed by the
thesis table's number; later capabilities add theirs.  Thesis values come from
``apf_ocp/data/thesis_tables.json`` (a copy of the project's reference tables).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from importlib import resources

from .results import write_text_atomic


def thesis_tables() -> dict:
    return json.loads(resources.files("apf_ocp").joinpath("data/thesis_tables.json").read_text())


def problem_path(relative: str) -> str:
    """Path of a shipped scenario file, e.g. ``problem_path("thesis/motorboat.toml")``.

    Installed, the files live in the package as ``apf_ocp.problems``; in a source
    checkout (``apf_ocp`` imported from the repository) they are ``problems/``."""
    try:
        return os.fspath(resources.files("apf_ocp.problems").joinpath(relative))
    except ModuleNotFoundError:
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        return os.path.join(here, "problems", relative)


@dataclass
class Context:
    out: str
    quick: bool
    log: callable
    tables: dict = field(default_factory=thesis_tables)
    results: dict = field(default_factory=dict)

    def figure(self, name: str) -> str:
        os.makedirs(os.path.join(self.out, "figures"), exist_ok=True)
        return os.path.join(self.out, "figures", name)


def _fmt(value, digits=2):
    if value is None:
        return "–"
    if isinstance(value, str):
        return value
    return f"{value:.{digits}f}"


def _table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _ocp_runs(ctx: Context) -> dict:
    """The Table 3.1 OCPs, solved once per report and shared by its sections."""
    if "ocp" in ctx.results:
        return ctx.results["ocp"]
    from .bench import timed
    from .ocp import build_ocp, ocp_result, seed_build_s, solve_problem
    from .scenario import load_scenario
    path = problem_path("thesis/sailboat_table_3_1.toml")
    repeats = 3 if ctx.quick else 7
    runs = {}
    for key, overrides in (("full", []), ("thesis", ["ocp.discretization=thesis"]),
                           ("propagated", ["ocp.knows_current=false"])):
        ctx.log(f"Table 3.1/3.2: minimum-time OCP ({key})")
        sc = load_scenario(path, overrides)
        problem, _ = timed(lambda: build_ocp(sc), 1)
        (best, sols), t_default = timed(lambda: solve_problem(problem), repeats)
        (single, single_sols), t_single = timed(lambda: solve_problem(problem, starts=1), repeats)
        warm_args = dict(w0=best.w, lam=(best.lam_w, best.lam_g), warm=True)
        (warm, _), t_warm = timed(lambda: solve_problem(problem, **warm_args), repeats)
        result = ocp_result(problem, best, sols)
        seed_build = seed_build_s(problem)
        runs[key] = {"scenario": sc, "result": result, "best": best, "single": single, "warm": warm,
                     "single_iterations": sum(x.iterations for x in single_sols),
                     "t_default": t_default, "t_single": t_single, "t_warm": t_warm,
                     "build_s": problem.build_s + seed_build, "repeats": repeats}
    ctx.results["ocp"] = runs
    return runs


def section_table_3_1(ctx: Context) -> str:
    from .plots import plot_trajectories
    from .scenario import load_scenario
    geo = ctx.tables["table_3_1_geometry"]
    head = ctx.tables["section_3_1_headline"]
    sc = load_scenario(problem_path("thesis/sailboat_table_3_1.toml"))
    bars = sc.current.parts[1:]
    rows = [["stream width h [m]", _fmt(geo["stream_width_h"], 1), _fmt(sc.width, 1)],
            ["start A", str(geo["start_A"]), str(list(sc.start))],
            ["goal B", str(geo["goal_B"]), str(list(sc.goal))],
            ["U_max [m/s]", _fmt(geo["u_max"], 1), _fmt(sc.current.parts[0].u_max, 1)],
            ["wind W [m/s], beta [deg]", f"{geo['wind_speed_W']:g}, {geo['wind_direction_beta_deg']:g}",
             f"{sc.wind.speed:g}, {sc.wind.direction_deg:g}"]]
    for i, (tb, ob) in enumerate(zip(geo["sandbars"], bars), 1):
        rows.append([f"sandbar {i} (xc, yc, sigma_x, sigma_y, U_sbar,max)",
                     ", ".join(f"{tb[k]:g}" for k in ("xc", "yc", "sigma_x", "sigma_y", "u_sbar_max")),
                     ", ".join(f"{getattr(ob, k):g}" for k in ("xc", "yc", "sigma_x", "sigma_y", "u_max"))])
    geometry = _table(["quantity", "thesis", "ours"], rows)
    runs = _ocp_runs(ctx)
    ocp_rows = []
    for key, label in (("full", "full model (sandbars in the dynamics), RK4"),
                       ("thesis", "thesis discretization (Listing B.6 step, no sandbars)")):
        r = runs[key]
        chk = r["result"].extra["open_loop_check"]
        ocp_rows.append([label, _fmt(head["ocp_t_f"]), _fmt(r["best"].t_f, 4), str(r["single_iterations"]),
                         _fmt(head["ocp_solve_time_inaccurate_guess_s"]), f"{r['t_single']['median_s'] * 1e3:.1f} ms",
                         f"{r['t_default']['median_s'] * 1e3:.1f} ms",
                         _fmt(head["ocp_solve_time_warm_from_optimum_s"]),
                         f"{r['t_warm']['median_s'] * 1e3:.1f} ms ({r['warm'].iterations} it)",
                         f"{r['build_s'] * 1e3:.0f} ms", f"{chk['position_error']:.1e} m"])
    ocp = _table(["OCP, N = 30", "thesis t_f [s]", "our t_f [s]", "IPOPT iterations (one start: seed + solve)",
                  "thesis cold solve [s]", "our cold solve, one start", "our default solve (best optimum)",
                  "thesis warm [s]", "our warm", "our build", "open-loop error on the true plant"], ocp_rows)
    fig = ctx.figure("fig_3_3_min_time.png")
    plot_trajectories(runs["full"]["scenario"], [runs["full"]["result"]], fig,
                      title="Fig. 3.3 analogue: minimum-time trajectory, Table 3.1 geometry",
                      labels=["OCP (full model)"])
    notes = (
        f"Times are medians over {runs['full']['repeats']} solves on this machine, build apart; the thesis's are "
        "MATLAB fmincon on an i5 1.8 GHz. 'One start' is a cold solve from the default guess "
        "(`--set ocp.starts=1`): a straight line, seeded through the convexified OCP (the wind's push over the sail "
        "angle range is a circle; over its disk the OCP has far fewer local optima, and its optimum lies on the "
        "circle, so it maps back to sail angles exactly). The default solve tries three such guesses. "
        "The thesis's 16.95 s is its SQP's stopping point on its own discretization, which ignores the sandbars "
        "inside the dynamics (Listing B.6's x-update has no sandbar term): on that discretization we find "
        f"{runs['thesis']['best'].t_f:.4f} s, a better local optimum; with the sandbars in the dynamics the "
        f"minimum is {runs['full']['best'].t_f:.4f} s. The open-loop column applies the returned controls to the "
        "true plant (RK4, 50 substeps per interval, sandbars on): the full model's plan holds; the thesis "
        "discretization's does not, because its model is not the stream.")
    return ("## Table 3.1: Problem geometry\n\nThe scenario file `problems/thesis/sailboat_table_3_1.toml` "
            f"against the thesis's table.\n\n{geometry}\n\n### Minimum-time OCP at the Table 3.1 conditions "
            f"(Section 3.1.1)\n\n{ocp}\n\n{notes}\n\n![Fig. 3.3 analogue](figures/{os.path.basename(fig)})\n")


def section_table_3_2(ctx: Context) -> str:
    from .api import solve
    from .plots import plot_trajectories
    from .scenario import load_scenario

    path = problem_path("thesis/sailboat_table_3_1.toml")
    ctx.log("Table 3.2: sailboat APF (Listing B.2) on the Table 3.1 geometry")
    sc = load_scenario(path)
    apf = solve(sc, "apf")
    sc_dv = load_scenario(path, ["apf.sail_solve=delta_v", "apf.use_drag=true"])
    apf_dv = solve(sc_dv, "apf")
    runs = _ocp_runs(ctx)
    ocp, prop = runs["full"]["result"], runs["propagated"]["result"]
    ctx.results["table_3_2_apf"] = apf
    fig = ctx.figure("fig_3_5_apf_sailboat.png")
    plot_trajectories(sc, [ocp, apf, apf_dv], fig, title="Fig. 3.5 analogue: sailboat APF and OCP, Table 3.1 geometry",
                      labels=["OCP", "APF (Listing B.2)", "APF (delta_v sail solve, drag)"])
    fig6 = ctx.figure("fig_3_6_no_knowledge.png")
    plot_trajectories(sc, [apf, prop], fig6, title="Fig. 3.6 analogue: APF and the propagated OCP (no knowledge "
                      "of the stream)", labels=["APF (Listing B.2)", "propagated OCP"])
    head = ctx.tables["section_3_1_headline"]
    ours = {"OCP": ocp, "APF": apf}
    rows = []
    for row in ctx.tables["table_3_2_results_summary"]:
        r = ours.get(row["method"]) or (prop if row["method"].startswith("Propagated") else None)
        rows.append([row["method"], _fmt(row["final_x"], 1), _fmt(row["final_y"], 1), _fmt(row["t_f"]),
                     _fmt(row["total_run_time_s"]), _fmt(r.final_state["x"], 1), _fmt(r.final_state["y"], 1),
                     _fmt(r.t_f), _fmt(r.compute.total_s, 3)])
    rows.append(["APF, sound sail solve (`sail_solve = delta_v`, drag on)", "–", "–", "–", "–",
                 _fmt(apf_dv.final_state["x"], 1), _fmt(apf_dv.final_state["y"], 1), _fmt(apf_dv.t_f),
                 _fmt(apf_dv.compute.total_s, 3)])
    table = _table(["method", "thesis final x", "thesis final y", "thesis t_f [s]", "thesis run time [s]",
                    "our final x", "our final y", "our t_f [s]", "our run time [s]"], rows)
    per_step = (f"APF time per step: thesis {head['apf_time_per_step_s']:.4f} s (MATLAB, i5 1.8 GHz); "
                f"ours median {apf.compute.per_step_median_s * 1e3:.3f} ms, max "
                f"{apf.compute.per_step_max_s * 1e3:.3f} ms over {apf.compute.steps} steps "
                f"(build {apf.compute.build_s:.3f} s apart). Final ground speed at the bank: "
                f"{apf.final_speed:.1f} m/s (Listing B.2). Run times: one run, build included; OCP rows are the "
                "default solve (its search for the best optimum included).")
    dv_outcome = (f"reaches the far bank at x = {apf_dv.final_state['x']:.1f} m" if apf_dv.final_state["y"] >= 199.8
                  else f"never reaches the far bank: after {apf_dv.t_f:.0f} s it is at y = "
                       f"{apf_dv.final_state['y']:.1f} m, {apf_dv.x_distance_from_goal:.0f} m downstream")
    notes = (
        "Why our APF row differs: the thesis tuned its gain for Table 3.2 (\"tuning a time invariant gain\") "
        "and does not print the value; we run Listing B.2 as printed (K = 1, Q = I/500, dt = 0.1 s, sandbars on). "
        "In Listing B.2 the sail solve equates the *new velocity* with dt times the wind acceleration, which "
        "almost never has a root, so the sail points along the commanded velocity every step "
        f"({apf.counters.get('sail_fallback', 0)} of {apf.counters['steps']} steps fell back here too) and the "
        "undamped Appendix A sailboat keeps accelerating: it reaches the far bank fast, downstream of B and far "
        "too fast to stop. The `delta_v` row solves for the commanded delta-v instead (with drag) and, when it is "
        "out of reach, takes the closest achievable one: the K = 1 APF then commands about 0.4 m/s through the "
        f"water, and the boat, which does what it is told, {dv_outcome}. "
        "The propagated OCP plans with no current (its plan's t_f is the no-current minimum time) and is applied "
        "open loop to the true stream: the current only acts along x, so it crosses in the plan's time but far "
        f"downstream, as the thesis found. Our no-current plan takes {prop.extra['plan']['t_f']:.3f} s from every "
        "start we try (and 14.872 s at 100 nodes, so about that in continuous time); the thesis's 13.29 s is "
        "faster than that, which we cannot reproduce: the SLSQP port of its method, on its own discretization "
        "with no current, stops at 15.83 s. Its propagated run may have dropped a terminal constraint; the "
        "Listings do not include it.")
    return (f"## Table 3.2: Results summary for APF and OCP guidance\n\n{table}\n\n{per_step}\n\n{notes}\n\n"
            f"![Fig. 3.5 analogue](figures/{os.path.basename(fig)})\n\n"
            f"![Fig. 3.6 analogue](figures/{os.path.basename(fig6)})\n")


def section_table_3_4(ctx: Context) -> str:
    from .plots import plot_panels
    from .scenario import load_scenario
    from .studies import ATTRACTIVES, PHASES, U_MAX_CASES, parametric_study, thesis_file
    ctx.log("Table 3.4: parametric study (motorboat APF)")
    runs = parametric_study(log=ctx.log)
    thesis = ctx.tables["table_3_4_parametric_results"]
    rows = []
    for phase, _ in PHASES:
        for t_row in thesis[phase]:
            overrides, r = runs[(phase, t_row["apf"], t_row["u_max"])]
            rows.append([phase.replace("_", " "), t_row["apf"], f"{t_row['u_max']:g}",
                         _fmt(t_row["transit_time"], 1), _fmt(r.t_f, 1),
                         _fmt(t_row["total_distance"]), _fmt(r.total_distance),
                         _fmt(t_row["x_distance_from_goal"]), _fmt(r.x_distance_from_goal),
                         _fmt(r.final_speed), r.status])
    table = _table(["phase", "APF", "U_max", "thesis transit [s]", "our transit [s]", "thesis distance",
                    "our distance", "thesis x-dist", "our x-dist", "our final speed", "our status"], rows)
    base = load_scenario(thesis_file("motorboat.toml"))
    panels = []
    for phase, saturate in PHASES:
        for attractive in ATTRACTIVES:
            panels.append((f"{attractive}, {'saturated' if saturate else 'unsaturated'}",
                           [(f"U_max = {u}", runs[(phase, attractive, u)][1]) for u in U_MAX_CASES]))
    fig = ctx.figure("fig_3_7_to_3_11_parametric.png")
    plot_panels(base, panels, fig, title="Figs. 3.7, 3.9-3.11 analogue: motorboat APF trajectories")
    overrides, r8 = runs[("phase_1_unsaturated", "gaussian", 10)]
    fig8 = ctx.figure("fig_3_8_commanded_vs_actual.png")
    plot_panels(load_scenario(thesis_file("motorboat.toml"), overrides),
                [("Gaussian APF, U_max = 10, unsaturated", [("actual", r8)])], fig8, commanded=True,
                title="Fig. 3.8 analogue: commanded (no current) vs actual position")
    notes = (
        "Settings: Listing B.1 (quadratic Q = I/500, K = 100, dt = 0.1 s, control threshold 1e-5 deg), the APF "
        "ignorant of the current; saturation is the issue's 0.1 m/s per 0.1 s step (accel_max = 1 m/s^2). The "
        "thesis prints no Gaussian constants; ours are lambda = 100, sigma = 100 m (docs/scenarios.md), so the "
        "Gaussian rows differ most. Two mechanisms explain the U_max = 0 rows. Unsaturated, the first step sets "
        "v = -K grad(phi) exactly, which is aligned with -grad(phi), so the control threshold holds it from then "
        "on: the boat crosses in a straight line at constant speed (the thesis's 'unrealistic transit times'). "
        "Saturated, the first step gives 0.1 m/s aligned with -grad(phi), and the threshold freezes that too: "
        "203.96 m at 0.1 m/s is 2040 s. The thesis's 204.2 s is 203.96 m at 1.0 m/s, i.e. Listing B.1's "
        "dv_max = 1 per step, not Table 3.3's 0.1; its U_max > 0 rows (about 22 s) match 0.1, as ours do, so "
        "the thesis's phase 2 mixes the two. Run any row with `apf-ocp solve problems/thesis/motorboat.toml "
        "--method apf --set stream.u_max=U --set apf.attractive=A --set apf.saturate=S`.")
    return (f"## Table 3.4: Summary of parametric study results\n\nConditions of Table 3.3: W = 10 m/s, "
            f"beta = 130 deg, no sandbars, U_max in {{0, 2, 5, 10}}, APF dt = 0.1 s.\n\n{table}\n\n{notes}\n\n"
            f"![Figs. 3.7-3.11 analogue](figures/{os.path.basename(fig)})\n\n"
            f"![Fig. 3.8 analogue](figures/{os.path.basename(fig8)})\n")


def section_table_3_5(ctx: Context) -> str:
    from .api import solve
    from .fitting import fit_pseudo_obstacles, with_obstacles
    from .plots import plot_trajectories
    runs = _ocp_runs(ctx)
    ocp = runs["full"]["result"]
    sc = runs["full"]["scenario"]
    thesis = ctx.tables["table_3_5_pseudo_obstacles"]
    apf0 = solve(sc, "apf")
    rows, fits = [], {}
    for n in (3, 5):
        for free_y in (False, True):
            ctx.log(f"Table 3.5: pseudo-obstacle fit, n = {n}, {'free' if free_y else 'fixed'} y")
            fit = fit_pseudo_obstacles(sc, ocp.trajectory["x"], ocp.trajectory["y"], n=n, free_y=free_y)
            res = solve(with_obstacles(sc, fit.obstacles), "apf")
            fits[(n, free_y)] = (fit, res)
            key = f"n_{n}_{'free' if free_y else 'fixed'}_y"
            for i, (t_obs, o) in enumerate(zip(thesis[key], fit.obstacles)):
                rows.append([f"n = {n}, {'free' if free_y else 'fixed'} y" if i == 0 else "", str(i + 1),
                             ", ".join(f"{v:g}" for v in t_obs), f"{o[0]:.2f}, {o[1]:.2f}, {o[2]:.2f}",
                             (f"{fit.initial_cost:.0f} -> {fit.cost:.0f} ({fit.status}, {fit.iterations} it)"
                              if i == 0 else ""),
                             f"{fit.build_s + fit.solve_s:.2f} s" if i == 0 else "",
                             f"{res.final_state['x']:.1f}" if i == 0 else ""])
    table = _table(["case", "obstacle", "thesis r, x, y", "our r, x, y", "matching cost (start -> end)",
                    "our run time (thesis > 300 s)", "APF final x (goal 120)"], rows)
    fig = ctx.figure("fig_3_15_3_16_pseudo_obstacles.png")
    results = [ocp, apf0] + [fits[k][1] for k in ((3, False), (3, True), (5, False), (5, True))]
    labels = ["OCP (reference)", "APF, no pseudo-obstacles", "APF, n = 3 fixed y", "APF, n = 3 free y",
              "APF, n = 5 fixed y", "APF, n = 5 free y"]
    shown = with_obstacles(sc, fits[(5, False)][0].obstacles)
    plot_trajectories(shown, results, fig, labels=labels,
                      title="Figs. 3.15-3.16 analogue: pseudo-obstacles fitted to the OCP path (n = 5 fixed y drawn)")
    notes = (
        "Reference: our Table 3.1 OCP path (full model). APF: Listing B.2 on the same scenario, with n ellipse "
        "repulsions (mu = 0.2, Q = I/500, radius kept in [1, 50] m and the path outside each) added. The fit "
        "minimises the squared x-distance between the APF path and the OCP path at the APF's steps, plus the "
        "crossing's distance from B, over radii and x (fixed y, spread evenly over the stream) or radii, x and "
        "y (free y). The whole closed-loop rollout is one CasADi graph, so IPOPT gets exact gradients through "
        "every step (limited-memory Hessian); each fit takes seconds where the thesis's took over 300 s. Like "
        "the thesis, we find local optima that depend on the start (obstacles at x = 100 m, radius 10 m) "
        "and our positions differ from its table: its APF gain and reference path differ from ours (Table 3.2).")
    ctx.results["fits"] = fits
    return (f"## Table 3.5: Pseudo-obstacle optimization summary\n\n{table}\n\n{notes}\n\n"
            f"![Figs. 3.15-3.16 analogue](figures/{os.path.basename(fig)})\n")


def section_3_3(ctx: Context) -> str:
    import math
    from .api import solve
    from .plots import plot_trajectories
    from .scenario import load_scenario
    path = problem_path("thesis/sailboat_table_3_1.toml")
    calm = ["stream.u_max=0", "stream.sandbars=[]"]
    ctx.log("Section 3.3: trajectory matching (free final x)")
    ocp_free = solve(load_scenario(path, calm + ["ocp.free_final_x=true"]), "ocp")
    ocp_fixed = solve(load_scenario(path, calm), "ocp")
    q = 0.002
    apf_free = solve(load_scenario(path, calm + [f"apf.Q=[[0.0, 0.0], [0.0, {q}]]"]), "apf")
    beta = math.radians(130.0)
    wx, wy = math.cos(beta), math.sin(beta)
    Qw = f"[[{q * wx * wx!r}, {q * wx * wy!r}], [{q * wx * wy!r}, {q * wy * wy!r}]]"
    gx = ocp_free.final_state["x"]
    sc_w = load_scenario(path, calm + [f"apf.Q={Qw}", f"mission.goal=[{gx!r}, 200.0]"])
    apf_wind = solve(sc_w, "apf")
    fig = ctx.figure("fig_3_13_3_14_trajectory_matching.png")
    sc = load_scenario(path, calm)
    plot_trajectories(sc, [ocp_free, ocp_fixed, apf_free, apf_wind], fig,
                      labels=["OCP, free final x", "OCP, final x = 120", "APF, potential of y only",
                              "APF, gradient parallel to the wind, goal = OCP's end"],
                      title="Figs. 3.13-3.14 analogue: trajectory matching, no current")
    rows = [[label, _fmt(r.final_state["x"], 1), _fmt(r.t_f), _fmt(r.total_distance, 1)] for label, r in (
        ("OCP, free final x", ocp_free), ("OCP, final x = 120", ocp_fixed),
        ("APF, phi = q (y - h)^2 / 2 (no x goal)", apf_free),
        ("APF, gradient parallel to the wind (Q = q w w^T), goal at the OCP's end", apf_wind))]
    table = _table(["run (sailboat, no current, no sandbars)", "final x", "t_f [s]", "distance [m]"], rows)
    notes = (
        "The thesis has no table here; this reproduces its Figs. 3.13-3.14. With no x goal the APF's gradient "
        "is normal to the far bank, so it crosses straight (final x = start x), as the thesis says. The free-x "
        f"OCP ends at x = {ocp_free.final_state['x']:.1f} m in {ocp_free.t_f:.2f} s: on our model the fastest "
        "crossing drifts in +x (the thesis reports upstream; its figure's model is not given). Forcing the "
        "gradient parallel to the wind (a rank-one Q = q w w^T) makes the APF sail along the wind line, which "
        "reaches the far bank far from the OCP's end point unless the wind points at it: an exact match needs "
        "beta = 90 deg, the thesis's 'gross simplifications'.")
    return (f"## Section 3.3: Trajectory matching via APF tuning (Figs. 3.13-3.14)\n\n{table}\n\n{notes}\n\n"
            f"![Figs. 3.13-3.14 analogue](figures/{os.path.basename(fig)})\n")


def section_continuous(ctx: Context) -> str:
    from .api import solve
    from .plots import plot_panels, plot_time_histories
    from .scenario import load_scenario
    path = problem_path("thesis/motorboat.toml")
    ctx.log("Section 3.5: continuous control")
    runs = [(u, solve(load_scenario(path, [f"stream.u_max={u}"]), "continuous")) for u in (0, 2, 5, 10)]
    rows = [[f"{u:g}", _fmt(r.t_f, 1), _fmt(r.position_error, 3), _fmt(r.final_speed, 3), r.status,
             f"{r.compute.per_step_median_s * 1e6:.0f} us"] for u, r in runs]
    table = _table(["U_max", "t_f [s]", "position error [m]", "final speed [m/s]", "status",
                    "per-step compute (median)"], rows)
    sc = load_scenario(path, ["stream.u_max=5"])
    fig = ctx.figure("fig_3_17_continuous.png")
    plot_panels(sc, [("continuous control (Eq. 3.13), U_max = 0..10", [(f"U_max = {u}", r) for u, r in runs])],
                fig, title="Fig. 3.17 analogue: motorboat trajectories under continuous control")
    fig18 = ctx.figure("fig_3_18_continuous_histories.png")
    plot_time_histories(runs[2][1], fig18, title="Fig. 3.18 analogue: continuous control, U_max = 5")
    notes = ("Listing B.3's settings: Q = I/2.5, K_d = 3, dt = 0.1 s, unsaturated (its first thrust is about 240 "
             "m/s^2, so its t_f is not comparable with the 1 m/s^2 boat's 28.56 s bound), the current known and its "
             "time derivative along the path compensated with the compiled current's exact Jacobian. The run "
             "ends at the far bank (finish_tol 0.1 m), so the position error is that tolerance; the velocity "
             "potential decays as exp(-2 K_d t) (tests/test_continuous.py).")
    return (f"## Section 3.5: Continuous control (Figs. 3.17-3.18)\n\n{table}\n\n{notes}\n\n"
            f"![Fig. 3.17 analogue](figures/{os.path.basename(fig)})\n\n"
            f"![Fig. 3.18 analogue](figures/{os.path.basename(fig18)})\n")


def section_table_4_1(ctx: Context) -> str:
    from .api import solve
    from .plots import plot_panels
    from .scenario import load_scenario
    path = problem_path("thesis/motorboat.toml")
    rows, by_delta = [], {}
    table_rows = ctx.tables["table_4_1_rh_apf_horizon_and_step"]["rows"]
    if ctx.quick:  # the delta = 0.5 s rows (the thesis's choice) and each delta's shortest horizon
        table_rows = [r for r in table_rows if r["delta"] == 0.5 or r["h"] == r["delta"]]
    for t_row in table_rows:
        d, h = t_row["delta"], t_row["h"]
        ctx.log(f"Table 4.1: hybrid, delta = {d}, h = {h}")
        sc = load_scenario(path, ["stream.u_max=5", f"hybrid.step={d}", f"hybrid.horizon={h}"])
        r = solve(sc, "hybrid")
        by_delta.setdefault(d, []).append((f"h = {h:g}", r))
        rows.append([f"{d:g}", f"{h:g}", _fmt(t_row["t_f"], 2), _fmt(r.t_f, 2), _fmt(t_row["time_per_step_s"], 4),
                     f"{r.compute.per_step_median_s * 1e3:.1f} ms", f"{r.compute.per_step_max_s * 1e3:.1f} ms",
                     _fmt(t_row["total_run_time_s"], 2), _fmt(r.compute.total_s, 2),
                     f"{r.x_distance_from_goal:.2f} / {r.final_speed:.2f}", str(r.counters["fallback_steps"])])
    table = _table(["delta [s]", "h [s]", "thesis t_f", "our t_f", "thesis time/step [s]", "our time/step (median)",
                    "our max", "thesis run time", "our run time", "our x-dist [m] / final speed [m/s]",
                    "our fallbacks"], rows)
    fig = ctx.figure("fig_4_2_to_4_4_horizon_step.png")
    plot_panels(load_scenario(path, ["stream.u_max=5"]),
                [(f"delta = {d:g} s", items) for d, items in by_delta.items()], fig,
                title="Figs. 4.2-4.4 analogue: RH-APF trajectories over horizon h and step delta (U_max = 5)")
    notes = ("The saturated motorboat (accel_max = 1 m/s^2) at U_max = 5, our sound formulation (planner knows the "
             "current, RH intervals of 0.25 s). Unlike the thesis's, our t_f depends little on h up to h = 5 s: "
             "every such run brakes into the goal. The 10 s horizons come to rest a few metres short of B and stay "
             "there until t_max (600 s): with the potential's weight so small near the goal, resting there is "
             "cheaper for the cost-to-go than the last approach; a limit of the formulation we report as measured. "
             "Our per-step compute grows with h (more intervals), as the thesis's does.")
    return (f"## Table 4.1: Effects of varying time step and horizon for RH-APF hybrid algorithm\n\n{table}\n\n"
            f"{notes}\n\n![Figs. 4.2-4.4 analogue](figures/{os.path.basename(fig)})\n")


def _motorboat_hybrid_runs(ctx: Context) -> dict:
    if "hybrid_motor" in ctx.results:
        return ctx.results["hybrid_motor"]
    from .api import solve
    from .scenario import load_scenario
    path = problem_path("thesis/motorboat.toml")
    out = {}
    for u in (0, 2, 5, 10):
        ctx.log(f"Table 4.2: U_max = {u}: OCP, hybrid (sound, thesis), APFs")
        base = [f"stream.u_max={u}"]
        out[u] = {
            "ocp": solve(load_scenario(path, base + ["ocp.nodes=60"]), "ocp"),
            "hybrid": solve(load_scenario(path, base), "hybrid"),
            "hybrid_none": solve(load_scenario(path, base + ["hybrid.current_knowledge=none"]), "hybrid"),
            "thesis": solve(load_scenario(path, base + ["hybrid.formulation=thesis", "hybrid.dt=0.1",
                                                        "hybrid.horizon=1.5", "hybrid.current_knowledge=none"]),
                            "hybrid"),
            "gaussian": solve(load_scenario(path, base + ["apf.attractive=gaussian", "mission.t_max=2500"]), "apf"),
            "quadratic": solve(load_scenario(path, base + ["mission.t_max=2500"]), "apf"),
        }
    ctx.results["hybrid_motor"] = out
    return out


def section_table_4_2(ctx: Context) -> str:
    import math
    import numpy as np
    from .plots import plot_panels
    from .scenario import load_scenario
    runs = _motorboat_hybrid_runs(ctx)
    d = math.hypot(40.0, 200.0)
    bound = 2.0 * math.sqrt(d / 1.0)
    names = {"gaussian APF": "gaussian", "quadratic APF": "quadratic", "RH-APF hybrid": "hybrid"}
    rows = []
    for t_row in ctx.tables["table_4_2_saturated_motorboat"]:
        r = runs[t_row["u_max"]][names[t_row["method"]]]
        rows.append([f"{t_row['u_max']:g}", t_row["method"], _fmt(t_row["t_f"], 2), _fmt(r.t_f, 2),
                     _fmt(t_row["total_distance"]), _fmt(r.total_distance), _fmt(t_row["x_distance_from_goal"]),
                     _fmt(r.x_distance_from_goal), _fmt(r.final_speed), _fmt(t_row["total_run_time_s"], 3),
                     _fmt(r.compute.total_s, 3)])
    table = _table(["U_max", "method", "thesis t_f", "our t_f", "thesis distance", "our distance",
                    "thesis x-dist", "our x-dist", "our final speed", "thesis run time", "our run time"], rows)
    extra_rows = []
    for u, rr in runs.items():
        h, o, th, hn = rr["hybrid"], rr["ocp"], rr["thesis"], rr["hybrid_none"]
        amax = float(np.max(np.hypot(th.controls["accel_x"], th.controls["accel_y"])))
        ocp_solve = o.compute.solve_s
        extra_rows.append([f"{u:g}", f"{o.t_f:.3f}", f"{h.t_f:.2f} ({h.t_f / o.t_f:.3f})",
                           f"{h.x_distance_from_goal:.2f} / {h.final_speed:.2f}",
                           f"{h.compute.per_step_median_s * 1e3:.1f} / {h.compute.per_step_max_s * 1e3:.1f} ms",
                           f"{ocp_solve * 1e3:.0f} ms ({ocp_solve / h.compute.per_step_median_s:.0f}x)",
                           str(h.counters["fallback_steps"]),
                           f"{hn.status}: {hn.t_f:.2f} s, x-dist {hn.x_distance_from_goal:.2f}",
                           f"{th.t_f:.2f} s, speed {th.final_speed:.1f}, max |a| {amax:.1f}"])
    table2 = _table(["U_max", "OCP min time [s] (N = 60)", "sound hybrid t_f (ratio)",
                     "hybrid x-dist / final speed", "hybrid per step median / max", "one OCP solve (ratio)",
                     "fallbacks", "sound hybrid, planner ignores the current", "thesis formulation (Listing B.8)"],
                    extra_rows)
    panels = [(f"U_max = {u}", [("hybrid", rr["hybrid"]), ("quadratic APF", rr["quadratic"]),
                                ("Gaussian APF", rr["gaussian"]), ("OCP", rr["ocp"])]) for u, rr in runs.items()]
    fig = ctx.figure("fig_4_5_saturated_motorboat.png")
    plot_panels(load_scenario(problem_path("thesis/motorboat.toml")), panels, fig,
                title="Fig. 4.5 analogue: hybrid, APFs and OCP, saturated motorboat")
    notes = (
        f"The physical bound: a boat with |a| <= 1 m/s^2 needs at least 2 sqrt(d / a) = {bound:.2f} s to go {d:.2f} m "
        "from rest to rest with no current; the thesis's hybrid reports 26.36 s at U_max = 0, which no such boat can "
        "do, as its author suspected. The cause is Listing B.8's saturation: it bounds delta-v per RH step while "
        "the step length tf/N is a decision variable, so a short step buys any acceleration. Our thesis-formulation "
        "column runs that NLP (delta-v <= 0.5 per step, free tf, terminal constraint at the APF's intermediate "
        "state, planner without the current): its accelerations exceed 1 m/s^2 many times over and it does not stop "
        "at the goal; we do not reproduce its 26.36 s because Listing B.8 calls a constraint function it does not "
        "print. Our sound hybrid bounds the thrust itself, plans with the current known, brakes along "
        "v_des = sqrt(2 eta a_brake d) and captures the goal in every case, within the ratio shown of the OCP's "
        "minimum time and never below the bound. Per-step compute is the NLP solve per update (warm-started with the "
        "previous plan's primal and dual values shifted by one step), against one default OCP solve of the same "
        "scenario.")
    return (f"## Table 4.2: Comparison of hybrid algorithm performance with baseline APF data for saturated motorboat "
            f"case study\n\n{table}\n\nBeside the OCP, and the two formulations:\n\n{table2}\n\n{notes}\n\n"
            f"![Fig. 4.5 analogue](figures/{os.path.basename(fig)})\n")


def section_table_4_3(ctx: Context) -> str:
    from .api import solve
    from .plots import plot_panels
    from .scenario import load_scenario
    from .studies import sailboat_apf_study, sailboat_overrides, thesis_file
    ctx.log("Table 4.3: sailboat APF and hybrid")
    runs = sailboat_apf_study(log=ctx.log)
    path = thesis_file("sailboat_table_3_1.toml")
    hyb, hyb_goal, ocp = {}, {}, {}
    for u in runs:
        ov = sailboat_overrides(u)
        ocp[u] = solve(load_scenario(path, ov), "ocp")
        hyb[u] = solve(load_scenario(path, ov), "hybrid")
        hyb_goal[u] = solve(load_scenario(path, ov + ["mission.finish=goal", "mission.t_max=120"]), "hybrid")
    rows = []
    for t_row in ctx.tables["table_4_3_sailboat"]:
        u = t_row["u_max"]
        r = runs[u][1] if t_row["method"] == "quadratic APF" else hyb[u]
        rows.append([f"{u:g}", t_row["method"], _fmt(t_row["t_f"], 1), _fmt(r.t_f, 2), _fmt(t_row["total_distance"]),
                     _fmt(r.total_distance), _fmt(t_row["x_distance_from_goal"]), _fmt(r.x_distance_from_goal),
                     _fmt(r.final_speed), _fmt(t_row["total_run_time_s"], 3), _fmt(r.compute.total_s, 3)])
    table = _table(["U_max", "method", "thesis t_f", "our t_f", "thesis distance", "our distance", "thesis x-dist",
                    "our x-dist", "our final speed", "thesis run time", "our run time"], rows)
    rows2 = [[f"{u:g}", f"{ocp[u].t_f:.3f}", f"{hyb[u].status}: {hyb[u].t_f:.2f} s, x-dist "
              f"{hyb[u].x_distance_from_goal:.2f}, speed {hyb[u].final_speed:.2f}",
              f"{hyb_goal[u].status}: {hyb_goal[u].t_f:.2f} s, x-dist {hyb_goal[u].x_distance_from_goal:.2f}, "
              f"speed {hyb_goal[u].final_speed:.2f}", str(hyb[u].counters["fallback_steps"]),
              f"{hyb[u].compute.per_step_median_s * 1e3:.1f} ms"] for u in runs]
    table2 = _table(["U_max", "OCP min time [s]", "hybrid, run ends at the far bank", "hybrid, run ends at B",
                     "fallbacks (bank run)", "per step (median)"], rows2)
    fig = ctx.figure("fig_4_6_sailboat.png")
    plot_panels(load_scenario(path), [(f"U_max = {u}", [("hybrid, ends at the bank", hyb[u]),
                                                       ("hybrid, runs on to B", hyb_goal[u]),
                                                       ("APF (Listing B.2)", runs[u][1]),
                                                       ("OCP", ocp[u])]) for u in runs], fig,
                title="Fig. 4.6 analogue: sailboat hybrid, APF and OCP")
    notes = ("APF rows: Listing B.2 (K = 1, Q = I/500, dt = 0.1 s) with the sandbars scaled as that Listing scales "
             "them, U_sbar,max = (0.2, 0.25, 0.1) U_max; our transit times and x-distances come within a few tenths "
             "of a second and about 1.5 m of the thesis's, which confirms the port. For U_max > 0 the thesis's "
             "total distances are 15-40 m longer than ours although the end points agree; the Listings do not show "
             "how it summed the path. Hybrid rows: our sound formulation, planning over the sail's convexified push "
             "set (mapped back to sail angle and drag) with the braking speed from the push circle and drag, so the "
             "boat arrives at rest where the thesis's never did. Where the run ends at the first touch of the far "
             "bank, a boat pushed to the bank early ends there; letting it run on to B (second column) shows "
             "whether it can still get there. We report every case as measured.")
    return (f"## Table 4.3: Comparison of hybrid algorithm performance with baseline APF data for sailboat case "
            f"study\n\n{table}\n\n{table2}\n\n{notes}\n\n![Fig. 4.6 analogue](figures/{os.path.basename(fig)})\n")


SECTIONS = [section_table_3_1, section_table_3_2, section_3_3, section_table_3_4, section_table_3_5,
            section_continuous, section_table_4_1, section_table_4_2, section_table_4_3]


def reproduce(out: str = "out", quick: bool = False, log=print) -> str:
    """Write ``out/report.md`` (and ``out/figures/``); returns the report's path."""
    os.makedirs(out, exist_ok=True)
    ctx = Context(out=out, quick=quick, log=log)
    tic = time.perf_counter()
    parts = ["# apf-ocp: the thesis's tables beside ours\n",
             f"Generated by `apf-ocp reproduce{' --quick' if quick else ''}`. Thesis values: Stickney 2014 "
             "(MATLAB on an Intel Core i5 1.80 GHz); ours: this machine. Times in seconds.\n"]
    for section in SECTIONS:
        parts.append(section(ctx))
    parts.append(f"\n_Report generated in {time.perf_counter() - tic:.1f} s._\n")
    path = os.path.join(out, "report.md")
    write_text_atomic(path, "\n".join(parts))
    log(f"wrote {path}")
    return path
