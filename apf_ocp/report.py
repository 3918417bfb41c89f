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
    """Path of a shipped scenario file, e.g. ``problem_path("thesis/motorboat.toml")``."""
    path = resources.files("apf_ocp.problems").joinpath(relative)
    return os.fspath(path)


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


def section_table_3_1(ctx: Context) -> str:
    from .scenario import load_scenario
    geo = ctx.tables["table_3_1_geometry"]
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
    return ("## Table 3.1: Problem geometry\n\nThe scenario file `problems/thesis/sailboat_table_3_1.toml` "
            "against the thesis's table.\n\n" + _table(["quantity", "thesis", "ours"], rows) + "\n")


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
    ctx.results["table_3_2_apf"] = apf
    fig = ctx.figure("fig_3_5_apf_sailboat.png")
    plot_trajectories(sc, [apf, apf_dv], fig, title="Fig. 3.5 analogue: sailboat APF, Table 3.1 geometry",
                      labels=["APF (Listing B.2)", "APF (delta_v sail solve, drag)"])
    head = ctx.tables["section_3_1_headline"]
    rows = []
    ours = {"APF": apf}
    for row in ctx.tables["table_3_2_results_summary"]:
        key = "APF" if row["method"] == "APF" else None
        r = ours.get(key) if key else None
        rows.append([row["method"], _fmt(row["final_x"], 1), _fmt(row["final_y"], 1), _fmt(row["t_f"]),
                     _fmt(row["total_run_time_s"]),
                     _fmt(r.final_state["x"], 1) if r else "not yet (OCP: issue 3)",
                     _fmt(r.final_state["y"], 1) if r else "–",
                     _fmt(r.t_f) if r else "–",
                     _fmt(r.compute.total_s, 3) if r else "–"])
    rows.append(["APF, sound sail solve (`sail_solve = delta_v`, drag on)", "–", "–", "–", "–",
                 _fmt(apf_dv.final_state["x"], 1), _fmt(apf_dv.final_state["y"], 1), _fmt(apf_dv.t_f),
                 _fmt(apf_dv.compute.total_s, 3)])
    table = _table(["method", "thesis final x", "thesis final y", "thesis t_f [s]", "thesis run time [s]",
                    "our final x", "our final y", "our t_f [s]", "our run time [s]"], rows)
    per_step = (f"APF time per step: thesis {head['apf_time_per_step_s']:.4f} s (MATLAB, i5 1.8 GHz); "
                f"ours median {apf.compute.per_step_median_s * 1e3:.3f} ms, max "
                f"{apf.compute.per_step_max_s * 1e3:.3f} ms over {apf.compute.steps} steps "
                f"(build {apf.compute.build_s:.3f} s apart). Final ground speed at the bank: "
                f"{apf.final_speed:.1f} m/s (Listing B.2), {apf_dv.final_speed:.1f} m/s (delta_v).")
    notes = (
        "Why our APF row differs: the thesis tuned its gain for Table 3.2 (\"tuning a time invariant gain\") "
        "and does not print the value; we run Listing B.2 as printed (K = 1, Q = I/500, dt = 0.1 s, sandbars on). "
        "In Listing B.2 the sail solve equates the *new velocity* with dt times the wind acceleration, which "
        "almost never has a root, so the sail points along the commanded velocity every step "
        f"({apf.counters.get('sail_fallback', 0)} of {apf.counters['steps']} steps fell back here too) and the "
        "undamped Appendix A sailboat keeps accelerating: it reaches the far bank fast, downstream of B and far "
        "too fast to stop. The `delta_v` row solves for the commanded delta-v instead and, when it is out of "
        "reach, takes the closest achievable one (what the thesis's text describes).")
    return (f"## Table 3.2: Results summary for APF and OCP guidance\n\n{table}\n\n{per_step}\n\n{notes}\n\n"
            f"![Fig. 3.5 analogue](figures/{os.path.basename(fig)})\n")


SECTIONS = [section_table_3_1, section_table_3_2]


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
