"""``apf-ocp reproduce``: every thesis table beside ours, in DIR/report.md, with figures.

Rendering only: each section in ``SECTIONS`` (``(ctx) -> markdown``) calls its study
(:mod:`apf_ocp.studies`), formats its table, fills its note (a template in
``apf_ocp/data/notes/``, with the studies' values and the scenarios' settings) and
draws its figure.  Thesis values come from ``apf_ocp/data/thesis_tables.json``.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from functools import cached_property

from .markdown import (count_words, fill_note, fmt, knowledge_text, matrix_text, md_section, md_table,
                       method_table, ms, num)
from ..figures import plots
from ..resources import thesis_tables
from ..sim.results import atomic_file, write_text_atomic
from ..studies import chapter3, chapter4


def _atomic(plot, at: int):
    """``plot`` (a :mod:`apf_ocp.figures.plots` function) with its figure file, positional
    argument ``at``, written through ``atomic_file``: Ctrl-C leaves no half a figure."""
    def draw(*args, **kwargs):
        args = list(args)
        with atomic_file(args[at]) as tmp:
            args[at] = tmp
            return plot(*args, **kwargs)
    return draw


plot_panels, plot_trajectories = _atomic(plots.plot_panels, 2), _atomic(plots.plot_trajectories, 2)
plot_time_histories = _atomic(plots.plot_time_histories, 1)


@dataclass
class Context:
    out: str
    quick: bool
    log: callable
    tables: dict = field(default_factory=thesis_tables)

    def figure(self, name: str) -> str:
        os.makedirs(os.path.join(self.out, "figures"), exist_ok=True)
        return os.path.join(self.out, "figures", name)

    @cached_property
    def ocp_runs(self) -> dict:
        """The Table 3.1 OCPs, solved once per report and shared by its sections."""
        return chapter3.table_3_1_ocp(self.quick, self.log)


def _sandbars(sc) -> str:
    return "sandbars on" if chapter3.sandbars(sc) else "no sandbars"


# ------------------------------------------------------------------ Chapter 3

def section_table_3_1(ctx: Context) -> str:
    geo, head = ctx.tables["table_3_1_geometry"], ctx.tables["section_3_1_headline"]
    g = chapter3.table_3_1_geometry()
    rows = [["stream width h [m]", fmt(geo["stream_width_h"], 1), fmt(g["width"], 1)],
            ["start A", str(geo["start_A"]), str(g["start"])], ["goal B", str(geo["goal_B"]), str(g["goal"])],
            ["U_max [m/s]", fmt(geo["u_max"], 1), fmt(g["u_max"], 1)],
            ["wind W [m/s], beta [deg]", f"{geo['wind_speed_W']:g}, {geo['wind_direction_beta_deg']:g}",
             f"{g['wind_speed']:g}, {g['wind_direction_deg']:g}"]]
    keys = ("xc", "yc", "sigma_x", "sigma_y")
    for i, (tb, ob) in enumerate(zip(geo["sandbars"], g["sandbars"]), 1):
        rows.append([f"sandbar {i} (xc, yc, sigma_x, sigma_y, U_sbar,max)",
                     ", ".join(f"{tb[k]:g}" for k in keys + ("u_sbar_max",)),
                     ", ".join(f"{ob[k]:g}" for k in keys + ("u_max",))])
    runs = ctx.ocp_runs
    full = runs["full"]
    ocp_rows = []
    for key, label in (("full", f"full model (sandbars in the dynamics), {full.scenario.ocp.discretization.upper()}"),
                       ("thesis", "thesis discretization (Listing B.6 step, no sandbars)")):
        r = runs[key]
        ocp_rows.append([label, fmt(head["ocp_t_f"]), fmt(r.t_f, 4), str(r.single_iterations),
                         fmt(head["ocp_solve_time_inaccurate_guess_s"]), ms(r.t_single["median_s"]),
                         ms(r.t_default["median_s"]), fmt(head["ocp_solve_time_warm_from_optimum_s"]),
                         f"{ms(r.t_warm['median_s'])} ({r.warm_iterations} it)", ms(r.build_s, 0),
                         f"{r.result.extra['open_loop_check']['position_error']:.1e} m"])
    ocp = md_table(f"OCP, N = {full.scenario.ocp.nodes} | thesis t_f [s] | our t_f [s] | IPOPT iterations (one start: "
                 "seed + solve) | thesis cold solve [s] | our cold solve, one start | our default solve (best optimum) "
                 "| thesis warm [s] | our warm | our build | open-loop error on the true plant", ocp_rows)
    fig = ctx.figure("fig_3_3_min_time.png")
    plot_trajectories(full.scenario, [full.result], fig, labels=["OCP (full model)"],
                      title="Fig. 3.3 analogue: minimum-time trajectory, Table 3.1 geometry")
    notes = fill_note("table_3_1", repeats=full.repeats, starts=count_words(full.scenario.ocp.starts),
                  thesis_t_f=fmt(head["ocp_t_f"]), thesis_discretization_t_f=f"{runs['thesis'].t_f:.4f}",
                  full_t_f=f"{full.t_f:.4f}", check_substeps=full.check_substeps)
    return md_section("Table 3.1: Problem geometry",
                    f"The scenario file `problems/thesis/{g['file']}` against the thesis's table.",
                    md_table("quantity | thesis | ours", rows),
                    "### Minimum-time OCP at the Table 3.1 conditions (Section 3.1.1)", ocp, notes,
                    figures=[("Fig. 3.3 analogue", fig)])


def section_table_3_2(ctx: Context) -> str:
    s = chapter3.table_3_2_apf(ctx.log)
    sc, apf, apf_dv = s["scenario"], s["apf"], s["apf_delta_v"]
    runs = ctx.ocp_runs
    ocp, prop = runs["full"].result, runs["propagated"].result
    fig = ctx.figure("fig_3_5_apf_sailboat.png")
    plot_trajectories(sc, [ocp, apf, apf_dv], fig, title="Fig. 3.5 analogue: sailboat APF and OCP, Table 3.1 geometry",
                      labels=["OCP", "APF (Listing B.2)", "APF (delta_v sail solve, drag)"])
    fig6 = ctx.figure("fig_3_6_no_knowledge.png")
    plot_trajectories(sc, [apf, prop], fig6, title="Fig. 3.6 analogue: APF and the propagated OCP (no knowledge "
                      "of the stream)", labels=["APF (Listing B.2)", "propagated OCP"])
    head, rows = ctx.tables["section_3_1_headline"], []
    thesis = ctx.tables["table_3_2_results_summary"] + [
        {"method": "APF, sound sail solve (`sail_solve = delta_v`, drag on)", "ours": apf_dv}]
    ours = {"OCP": ocp, "APF": apf}
    for row in thesis:
        r = row["ours"] if "ours" in row else prop if row["method"].startswith("Propagated") else ours[row["method"]]
        thesis_cells = [fmt(row.get(k), d) for k, d in (("final_x", 1), ("final_y", 1), ("t_f", 2),
                                                          ("total_run_time_s", 2))]
        rows.append([row["method"], *thesis_cells, fmt(r.final_state["x"], 1), fmt(r.final_state["y"], 1),
                     fmt(r.t_f), fmt(r.compute.total_s, 3)])
    table = md_table("method | thesis final x | thesis final y | thesis t_f [s] | thesis run time [s] | our final x | "
                   "our final y | our t_f [s] | our run time [s]", rows)
    outcome = (f"reaches the far bank at x = {apf_dv.final_state['x']:.1f} m" if s["delta_v_reached_bank"] else
               f"never reaches the far bank: after {apf_dv.t_f:.0f} s it is at y = "
               f"{apf_dv.final_state['y']:.1f} m, {apf_dv.x_distance_from_goal:.0f} m downstream")
    thesis_propagated = next(row["t_f"] for row in thesis if row["method"].startswith("Propagated"))
    notes = fill_note("table_3_2", thesis_per_step=f"{head['apf_time_per_step_s']:.4f}",
                  per_step_median=f"{apf.compute.per_step_median_s * 1e3:.3f}",
                  per_step_max=f"{apf.compute.per_step_max_s * 1e3:.3f}", steps=apf.compute.steps,
                  build=f"{apf.compute.build_s:.3f}", final_speed=f"{apf.final_speed:.1f}", gain=sc.apf.gain,
                  Q=matrix_text(sc.apf.Q), dt=sc.apf.dt, sandbars=_sandbars(sc),
                  fallbacks=apf.counters.get("sail_fallback", 0), counted_steps=apf.counters["steps"],
                  command=f"{s['delta_v_start_command']:.1f}", delta_v_outcome=outcome,
                  plan_t_f=f"{prop.extra['plan']['t_f']:.3f}", fine_plan_t_f=f"{s['fine_plan_t_f']:.3f}",
                  fine_nodes=s["fine_nodes"], thesis_propagated_t_f=fmt(thesis_propagated))
    return md_section("Table 3.2: Results summary for APF and OCP guidance", table, notes,
                    figures=[("Fig. 3.5 analogue", fig), ("Fig. 3.6 analogue", fig6)])


def section_3_3(ctx: Context) -> str:
    s = chapter3.section_3_3(ctx.log)
    sc, free = s["scenario"], s["ocp_free"]
    runs = [("OCP, free final x", free), (f"OCP, final x = {sc.goal[0]:g}", s["ocp_fixed"]),
            ("APF, phi = q (y - h)^2 / 2 (no x goal)", s["apf_free"]),
            ("APF, gradient parallel to the wind (Q = q w w^T), goal at the OCP's end", s["apf_wind"])]
    fig = ctx.figure("fig_3_13_3_14_trajectory_matching.png")
    plot_trajectories(sc, [r for _, r in runs], fig, title="Figs. 3.13-3.14 analogue: trajectory matching, no current",
                      labels=[runs[0][0], runs[1][0], "APF, potential of y only",
                              "APF, gradient parallel to the wind, goal = OCP's end"])
    rows = [[label, fmt(r.final_state["x"], 1), fmt(r.t_f), fmt(r.total_distance, 1)] for label, r in runs]
    table = md_table(f"run (sailboat, no current, {_sandbars(sc)}) | final x | t_f [s] | distance [m]", rows)
    notes = fill_note("section_3_3", free_x=f"{free.final_state['x']:.1f}", free_t_f=f"{free.t_f:.2f}")
    return md_section("Section 3.3: Trajectory matching via APF tuning (Figs. 3.13-3.14)", table, notes,
                    figures=[("Figs. 3.13-3.14 analogue", fig)])


def section_table_3_4(ctx: Context) -> str:
    s = chapter3.table_3_4(ctx.log)
    runs, base = s["runs"], s["scenario"]
    thesis = ctx.tables["table_3_4_parametric_results"]
    rows = []
    for phase, _ in chapter3.PHASES:
        for t in thesis[phase]:
            r = runs[(phase, t["apf"], t["u_max"])][1]
            rows.append([phase.replace("_", " "), t["apf"], f"{t['u_max']:g}", fmt(t["transit_time"], 1),
                         fmt(r.t_f, 1), fmt(t["total_distance"]), fmt(r.total_distance),
                         fmt(t["x_distance_from_goal"]), fmt(r.x_distance_from_goal), fmt(r.final_speed), r.status])
    table = md_table("phase | APF | U_max | thesis transit [s] | our transit [s] | thesis distance | our distance | "
                   "thesis x-dist | our x-dist | our final speed | our status", rows)
    panels = [(f"{attractive}, {'saturated' if saturate else 'unsaturated'}",
               [(f"U_max = {u}", runs[(phase, attractive, u)][1]) for u in chapter3.U_MAX_CASES])
              for phase, saturate in chapter3.PHASES for attractive in chapter3.ATTRACTIVES]
    fig = ctx.figure("fig_3_7_to_3_11_parametric.png")
    plot_panels(base, panels, fig, title="Figs. 3.7, 3.9-3.11 analogue: motorboat APF trajectories")
    (sc8, r8), (phase8, attractive8, u8) = s["fig_3_8"], chapter3.FIG_3_8_CASE
    fig8 = ctx.figure("fig_3_8_commanded_vs_actual.png")
    plot_panels(sc8, [(f"{attractive8.capitalize()} APF, U_max = {u8}, {phase8.split('_')[-1]}", [("actual", r8)])],
                fig8, commanded=True, title="Fig. 3.8 analogue: commanded (no current) vs actual position")
    apf, dv, sigma = base.apf, s["saturated_step_dv"], base.apf.gaussian_sigma
    creep = next(t for t in thesis["phase_2_saturated"] if t["apf"] == apf.attractive and t["u_max"] == 0)
    notes = fill_note("table_3_4", Q=matrix_text(apf.Q), gain=apf.gain, dt=apf.dt, threshold=apf.threshold_deg,
                  knowledge=knowledge_text(apf.knowledge_scale, "ignorant of the current", "knowing the current"),
                  step_dv=dv, accel_max=base.vehicle.accel_max, gaussian_lambda=apf.gaussian_lambda,
                  gaussian_sigma=num(sigma[0]) if sigma[0] == sigma[1] else f"({num(sigma[0])}, {num(sigma[1])})",
                  distance=f"{s['distance']:.2f}", creep_time=f"{s['distance'] / dv:.0f}",
                  thesis_creep_t_f=fmt(creep["transit_time"], 1),
                  thesis_creep_speed=f"{s['distance'] / creep['transit_time']:.1f}", file=chapter3.MOTORBOAT,
                  table_3_3_dv=ctx.tables["table_3_3_parametric_conditions"]["saturation_dv_max_per_step_phase_2"])
    conditions = (f"Conditions of Table 3.3: W = {num(base.wind.speed)} m/s, beta = {num(base.wind.direction_deg)} "
                  f"deg, {_sandbars(base)}, U_max in {{{', '.join(str(u) for u in chapter3.U_MAX_CASES)}}}, "
                  f"APF dt = {num(apf.dt)} s.")
    return md_section("Table 3.4: Summary of parametric study results", conditions, table, notes,
                    figures=[("Figs. 3.7-3.11 analogue", fig), ("Fig. 3.8 analogue", fig8)])


def section_table_3_5(ctx: Context) -> str:
    s = chapter3.table_3_5(ctx.ocp_runs["full"], ctx.log)
    sc, fits = s["scenario"], s["fits"]
    thesis = ctx.tables["table_3_5_pseudo_obstacles"]
    rows = []
    for (n, free_y), case in fits.items():
        fit, y = case["fit"], "free" if free_y else "fixed"
        for i, (t_obs, o) in enumerate(zip(thesis[f"n_{n}_{y}_y"], fit.obstacles)):
            once = [f"{fit.initial_cost:.0f} -> {fit.cost:.0f} ({fit.iterations} it, stop: {fit.stop})",
                    f"{fit.build_s + fit.solve_s:.2f} s", f"{case['result'].final_state['x']:.1f}"]
            rows.append([f"n = {n}, {y} y" if i == 0 else "", str(i + 1), ", ".join(f"{v:g}" for v in t_obs),
                         f"{o[0]:.2f}, {o[1]:.2f}, {o[2]:.2f}"] + (once if i == 0 else ["", "", ""]))
    table = md_table(f"case | obstacle | thesis r, x, y | our r, x, y | matching cost (start -> end) | our run time "
                   f"(thesis > {thesis['run_time_s_lower_bound']:g} s) | APF final x (goal {sc.goal[0]:g})", rows)
    fig = ctx.figure("fig_3_15_3_16_pseudo_obstacles.png")
    labels = ["OCP (reference)", "APF, no pseudo-obstacles"] + [
        f"APF, n = {n} {'free' if free_y else 'fixed'} y" for n, free_y in fits]
    shown = (5, False)
    plot_trajectories(fits[shown]["scenario"], [s["reference"], s["apf"]] + [c["result"] for c in fits.values()],
                      fig, labels=labels, title="Figs. 3.15-3.16 analogue: pseudo-obstacles fitted to the OCP path "
                      f"(n = {shown[0]} {'free' if shown[1] else 'fixed'} y drawn)")
    notes = fill_note("table_3_5", mu=s["mu"], Q=matrix_text(sc.apf.Q), thesis_run_time=thesis["run_time_s_lower_bound"],
                  x_init=s["x_init"], radius0=s["radius0"], window=s["stopping"]["window"],
                  ftol_percent=100 * s["stopping"]["ftol"], xtol=s["stopping"]["xtol"])
    return md_section("Table 3.5: Pseudo-obstacle optimization summary", table, notes,
                    figures=[("Figs. 3.15-3.16 analogue", fig)])


def section_continuous(ctx: Context) -> str:
    s = chapter3.section_3_5(ctx.log)
    runs, sc, u_hist = s["runs"], s["scenario"], s["history_u_max"]
    rows = [[f"{u:g}", fmt(r.t_f, 1), fmt(r.position_error, 3), fmt(r.final_speed, 3), r.status,
             f"{r.compute.per_step_median_s * 1e6:.0f} us",
             f"{s['limited'][u].status}: {s['limited'][u].t_f:.1f} s, limited {s['limited'][u].counters['limited_steps']}"
             f" of {s['limited'][u].compute.steps} steps"] for u, r in runs.items()]
    table = md_table("U_max | t_f [s] (idealized boat) | position error [m] | final speed [m/s] | status | per-step "
                     f"compute (median) | the file's boat (accel_max = {num(sc.vehicle.accel_max)} m/s^2)", rows)
    fig = ctx.figure("fig_3_17_continuous.png")
    plot_panels(sc, [(f"continuous control (Eq. 3.13), U_max = {min(runs)}..{max(runs)}",
                      [(f"U_max = {u}", r) for u, r in runs.items()])],
                fig, title="Fig. 3.17 analogue: motorboat trajectories under continuous control")
    fig18 = ctx.figure("fig_3_18_continuous_histories.png")
    plot_time_histories(runs[u_hist], fig18, title=f"Fig. 3.18 analogue: continuous control, U_max = {u_hist}")
    c = sc.continuous
    notes = fill_note("section_3_5", Q=matrix_text(c.Q), kd=c.kd, dt=c.dt,
                  saturation="saturated at accel_max" if c.saturate else "unsaturated",
                  first_thrust=float(f"{s['first_thrust'][u_hist]:.2g}"), accel_max=sc.vehicle.accel_max,
                  bound=f"{s['bound_s']:.2f}", finish_tol=sc.mission.finish_tol,
                  knowledge=knowledge_text(c.knowledge_scale, "the current unknown", "the current known"))
    return md_section("Section 3.5: Continuous control (Figs. 3.17-3.18)", table, notes,
                    figures=[("Fig. 3.17 analogue", fig), ("Fig. 3.18 analogue", fig18)])


# ------------------------------------------------------------------ Chapter 4

def _horizon_outcome(runs, mission) -> str:
    """What the Table 4.1 runs did, measured: which captured the goal, which did not and how."""
    ok = [f"{h:g}" for h in sorted({h for (d, h), r in runs.items() if r.converged})]
    missed = [f"h = {h:g} s (delta = {d:g} s) ends {r.position_error:.2f} m from B at {r.final_speed:.2f} m/s"
              for (d, h), r in runs.items() if not r.converged]
    text = f"The runs with h = {', '.join(ok)} s brake into the goal." if ok else ""
    if missed:
        text += (f" Not converged: {'; '.join(missed)} (goal_tol {mission.goal_tol:g} m, speed_tol "
                 f"{mission.speed_tol:g} m/s): they reach the far bank too fast, a limit of this cost-to-go that "
                 "we report as measured.")
    return text.strip()


def section_table_4_1(ctx: Context) -> str:
    s = chapter4.table_4_1(ctx.quick, ctx.log)
    sc = s["scenario"]
    thesis = {(r["delta"], r["h"]): r for r in ctx.tables["table_4_1_rh_apf_horizon_and_step"]["rows"]}
    rows, by_delta = [], {}
    for (d, h), r in s["runs"].items():
        t = thesis[(d, h)]
        by_delta.setdefault(d, []).append((f"h = {h:g}", r))
        rows.append([f"{d:g}", f"{h:g}", fmt(t["t_f"], 2), fmt(r.t_f, 2), fmt(t["time_per_step_s"], 4),
                     ms(r.compute.per_step_median_s), ms(r.compute.per_step_max_s), fmt(t["total_run_time_s"], 2),
                     fmt(r.compute.total_s, 2), f"{r.x_distance_from_goal:.2f} / {r.final_speed:.2f}",
                     str(r.counters["fallback_steps"])])
    table = md_table("delta [s] | h [s] | thesis t_f | our t_f | thesis time/step [s] | our time/step (median) | our max "
                   "| thesis run time | our run time | our x-dist [m] / final speed [m/s] | our fallbacks", rows)
    fig = ctx.figure("fig_4_2_to_4_4_horizon_step.png")
    plot_panels(sc, [(f"delta = {d:g} s", items) for d, items in by_delta.items()], fig,
                title="Figs. 4.2-4.4 analogue: RH-APF trajectories over horizon h and step delta "
                      f"(U_max = {s['u_max']})")
    hyb = sc.hybrid
    notes = fill_note("table_4_1", accel_max=sc.vehicle.accel_max, u_max=s["u_max"], formulation=hyb.formulation,
                  knowledge=knowledge_text(hyb.knowledge_scale, "ignores the current", "knows the current"),
                  rh_dt=hyb.dt, outcome=_horizon_outcome(s["runs"], sc.mission))
    return md_section("Table 4.1: Effects of varying time step and horizon for RH-APF hybrid algorithm", table, notes,
                    figures=[("Figs. 4.2-4.4 analogue", fig)])


def section_table_4_2(ctx: Context) -> str:
    s = chapter4.table_4_2(ctx.log)
    runs, sc = s["runs"], s["scenario"]
    names = {"gaussian APF": "gaussian", "quadratic APF": "quadratic", "RH-APF hybrid": "hybrid"}
    thesis = ctx.tables["table_4_2_saturated_motorboat"]
    table = method_table(thesis, lambda t: runs[t["u_max"]][names[t["method"]]], 2)
    extra_rows = []
    for u, rr in runs.items():
        h, o, th, hn = rr["hybrid"], rr["ocp"], rr["thesis"], rr["hybrid_none"]
        ocp_solve, per_step = o.compute.solve_s, h.compute.per_step_median_s
        extra_rows.append([f"{u:g}", f"{o.t_f:.3f}", f"{h.t_f:.2f} ({h.t_f / o.t_f:.3f})",
                           f"{h.x_distance_from_goal:.2f} / {h.final_speed:.2f}",
                           f"{per_step * 1e3:.1f} / {ms(h.compute.per_step_max_s)}",
                           f"{ms(ocp_solve, 0)} ({ocp_solve / per_step:.0f}x)", str(h.counters["fallback_steps"]),
                           f"{hn.status}: {hn.t_f:.2f} s, x-dist {hn.x_distance_from_goal:.2f}",
                           f"{th.t_f:.2f} s, speed {th.final_speed:.1f}, max |a| {s['thesis_max_accel'][u]:.1f}"])
    table2 = md_table(f"U_max | OCP min time [s] (N = {s['ocp_nodes']}) | sound hybrid t_f (ratio) | hybrid x-dist / "
                    "final speed | hybrid per step median / max | one OCP solve (ratio) | fallbacks | sound hybrid, "
                    "planner ignores the current | thesis formulation (Listing B.8)", extra_rows)
    panels = [(f"U_max = {u}", [("hybrid", rr["hybrid"]), ("quadratic APF", rr["quadratic"]),
                                ("Gaussian APF", rr["gaussian"]), ("OCP", rr["ocp"])]) for u, rr in runs.items()]
    fig = ctx.figure("fig_4_5_saturated_motorboat.png")
    plot_panels(sc, panels, fig, title="Fig. 4.5 analogue: hybrid, APFs and OCP, saturated motorboat")
    thesis_t_f = next(t["t_f"] for t in thesis if t["u_max"] == 0 and names[t["method"]] == "hybrid")
    notes = fill_note("table_4_2", accel_max=sc.vehicle.accel_max, bound=f"{s['bound_s']:.2f}",
                  distance=f"{s['distance']:.2f}", thesis_t_f=fmt(thesis_t_f),
                  dv_max=s["thesis_scenario"].hybrid.thesis_dv_max)
    return md_section("Table 4.2: Comparison of hybrid algorithm performance with baseline APF data for saturated "
                    "motorboat case study", table, "Beside the OCP, and the two formulations:", table2, notes,
                    figures=[("Fig. 4.5 analogue", fig)])


def section_table_4_3(ctx: Context) -> str:
    s = chapter4.table_4_3(ctx.log)
    apf, sc = s["apf"], s["scenario"]
    hyb, hyb_goal, ocp = ({u: rr[k] for u, rr in s["hybrid"].items()} for k in ("hybrid", "hybrid_goal", "ocp"))
    table = method_table(ctx.tables["table_4_3_sailboat"],
                          lambda t: apf[t["u_max"]][1] if t["method"] == "quadratic APF" else hyb[t["u_max"]], 1)

    def outcome(r):
        return f"{r.status}: {r.t_f:.2f} s, x-dist {r.x_distance_from_goal:.2f}, speed {r.final_speed:.2f}"
    rows2 = [[f"{u:g}", f"{ocp[u].t_f:.3f}", outcome(hyb[u]), outcome(hyb_goal[u]),
              str(hyb[u].counters["fallback_steps"]), ms(hyb[u].compute.per_step_median_s)] for u in hyb]
    table2 = md_table("U_max | OCP min time [s] | hybrid, run ends at the far bank | hybrid, run ends at B | "
                    "fallbacks (bank run) | per step (median)", rows2)
    fig = ctx.figure("fig_4_6_sailboat.png")
    plot_panels(sc, [(f"U_max = {u}", [("hybrid, ends at the bank", hyb[u]), ("hybrid, runs on to B", hyb_goal[u]),
                                       ("APF (Listing B.2)", apf[u][1]), ("OCP", ocp[u])]) for u in hyb], fig,
                title="Fig. 4.6 analogue: sailboat hybrid, APF and OCP")
    notes = fill_note("table_4_3", gain=sc.apf.gain, Q=matrix_text(sc.apf.Q), dt=sc.apf.dt,
                  fractions=", ".join(num(f) for f in s["sandbar_fractions"]))
    return md_section("Table 4.3: Comparison of hybrid algorithm performance with baseline APF data for sailboat case "
                    "study", table, table2, notes, figures=[("Fig. 4.6 analogue", fig)])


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
