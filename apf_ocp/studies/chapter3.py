"""Chapter 3 studies: the sailboat OCP and APF (Tables 3.1, 3.2), trajectory matching
(Section 3.3), the motorboat parametric study (Tables 3.3/3.4), pseudo-obstacle fits
(Table 3.5) and continuous control (Section 3.5).

Every study runs the thesis's scenario files with ``--set``-style overrides, so
each number can be re-run from the CLI, and returns Results and the numbers its
table needs; rendering (tables, notes, figures) is :mod:`apf_ocp.report`'s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..ocp.fitting import FTOL, WINDOW, XTOL, fit_pseudo_obstacles, with_obstacles
from ..ocp import CHECK_SUBSTEPS, build_ocp, ocp_result, seed_build_s, solve_problem
from .timing import timed
from .common import MOTORBOAT, SAILBOAT, crossing_distance, rest_to_rest_time, sandbars, say, solve, thesis_scenario

# ------------------------------------------------------------------ Table 3.1

#: Table 3.1's OCPs: key -> overrides of the sailboat file
OCP_CASES = (("full", ()), ("thesis", ("ocp.discretization=thesis",)),
             ("propagated", ("ocp.knows_current=false",)))


@dataclass
class OCPRun:
    """One Table 3.1 OCP: the default solve as a Result, and its timings ([s])."""
    scenario: object
    overrides: list
    result: object           # Result of the default solve (the best optimum of its starts)
    t_f: float               # the best optimum's final time
    single_iterations: int   # IPOPT iterations of one cold start (seed + solve)
    warm_iterations: int     # IPOPT iterations of the warm start from the optimum
    t_single: dict           # timed() stats of one cold start
    t_default: dict          # ... of the default solve
    t_warm: dict             # ... of the warm start from the optimum
    build_s: float           # build, the seeding NLP's included
    repeats: int
    check_substeps: int      # RK4 substeps per interval of the open-loop check on the true plant


def table_3_1_geometry() -> dict:
    """The Table 3.1 scenario file's geometry: stream, A, B, wind and sandbars."""
    sc = thesis_scenario(SAILBOAT)
    return {"scenario": sc, "file": SAILBOAT, "width": sc.width, "start": list(sc.start), "goal": list(sc.goal),
            "u_max": sc.current.parts[0].u_max, "wind_speed": sc.wind.speed,
            "wind_direction_deg": sc.wind.direction_deg,
            "sandbars": [{k: getattr(b, k) for k in ("xc", "yc", "sigma_x", "sigma_y", "u_max")}
                         for b in sandbars(sc)]}


def table_3_1_ocp(quick: bool = False, log=None) -> dict:
    """The Table 3.1 OCPs (full model, thesis discretization, propagated without the
    current), each built once and solved ``repeats`` times per variant: one cold start,
    the default solve, a warm start from the optimum.  Returns {key: OCPRun}."""
    repeats = 3 if quick else 7
    runs = {}
    for key, overrides in OCP_CASES:
        say(log, f"Table 3.1/3.2: minimum-time OCP ({key})")
        sc = thesis_scenario(SAILBOAT, overrides)
        problem, _ = timed(lambda: build_ocp(sc), 1)
        (best, sols), t_default = timed(lambda: solve_problem(problem), repeats)
        (single, single_sols), t_single = timed(lambda: solve_problem(problem, starts=1), repeats)
        warm_args = dict(w0=best.w, lam=(best.lam_w, best.lam_g), warm=True)
        (warm, _), t_warm = timed(lambda: solve_problem(problem, **warm_args), repeats)
        runs[key] = OCPRun(scenario=sc, overrides=list(overrides), result=ocp_result(problem, best, sols),
                           t_f=best.t_f, single_iterations=sum(x.iterations for x in single_sols),
                           warm_iterations=warm.iterations, t_single=t_single, t_default=t_default, t_warm=t_warm,
                           build_s=problem.build_s + seed_build_s(problem), repeats=repeats,
                           check_substeps=CHECK_SUBSTEPS)
    return runs


# ------------------------------------------------------------------ Table 3.2

#: the sound sail solve of the Table 3.2 extra row
DELTA_V_SAIL = ("apf.sail_solve=delta_v", "apf.use_drag=true")
#: nodes of the finer no-current plan (its continuous-time limit)
FINE_NODES = 100


def table_3_2_apf(log=None) -> dict:
    """Table 3.2's APF rows on the Table 3.1 geometry: Listing B.2 as printed and the
    sound sail solve; and the no-current plan at ``FINE_NODES`` nodes (the propagated
    OCP's plan, refined).  The OCP rows are :func:`table_3_1_ocp`'s."""
    say(log, "Table 3.2: sailboat APF (Listing B.2) on the Table 3.1 geometry")
    sc = thesis_scenario(SAILBOAT)
    apf = solve(sc, "apf")
    sc_dv = thesis_scenario(SAILBOAT, DELTA_V_SAIL)
    apf_dv = solve(sc_dv, "apf")
    fine = solve(thesis_scenario(SAILBOAT, ["ocp.knows_current=false", f"ocp.nodes={FINE_NODES}"]), "ocp")
    to_goal = np.subtract(sc_dv.goal, sc_dv.start)
    return {"scenario": sc, "apf": apf, "delta_v_scenario": sc_dv, "apf_delta_v": apf_dv,
            # the delta-v the APF commands from rest at A, gain |Q (B - A)| [m/s]
            "delta_v_start_command": float(sc_dv.apf.gain * np.linalg.norm(np.asarray(sc_dv.apf.Q) @ to_goal)),
            "delta_v_reached_bank": apf_dv.final_state["y"] >= sc_dv.goal[1] - 2 * sc_dv.mission.finish_tol,
            "fine_nodes": FINE_NODES, "fine_plan_t_f": fine.extra["plan"]["t_f"]}


# ------------------------------------------------------------------ Section 3.3

#: Section 3.3 runs in still water: no current, no sandbars
CALM = ("stream.u_max=0", "stream.sandbars=[]")


def section_3_3(log=None) -> dict:
    """Trajectory matching (Figs. 3.13-3.14): the free-x and fixed-x OCPs, the APF with a
    potential of y only, and the APF with its gradient parallel to the wind, goal at the
    free OCP's end.  q is the file's APF Q_yy."""
    say(log, "Section 3.3: trajectory matching (free final x)")
    sc = thesis_scenario(SAILBOAT, CALM)
    ocp_free = solve(thesis_scenario(SAILBOAT, CALM + ("ocp.free_final_x=true",)), "ocp")
    ocp_fixed = solve(thesis_scenario(SAILBOAT, CALM), "ocp")
    q = sc.apf.Q[1][1]
    apf_free = solve(thesis_scenario(SAILBOAT, CALM + (f"apf.Q=[[0.0, 0.0], [0.0, {q}]]",)), "apf")
    wx, wy = math.cos(sc.wind.direction), math.sin(sc.wind.direction)
    Qw = f"[[{q * wx * wx!r}, {q * wx * wy!r}], [{q * wx * wy!r}, {q * wy * wy!r}]]"
    wind_goal = f"mission.goal=[{ocp_free.final_state['x']!r}, {sc.goal[1]!r}]"
    apf_wind = solve(thesis_scenario(SAILBOAT, CALM + (f"apf.Q={Qw}", wind_goal)), "apf")
    return {"scenario": sc, "q": q, "ocp_free": ocp_free, "ocp_fixed": ocp_fixed, "apf_free": apf_free,
            "apf_wind": apf_wind}


# ------------------------------------------------------------------ Tables 3.3 / 3.4

#: Table 3.3: U_max cases, attractive potentials and the two phases
U_MAX_CASES = (0, 2, 5, 10)
ATTRACTIVES = ("gaussian", "quadratic")
PHASES = (("phase_1_unsaturated", False), ("phase_2_saturated", True))
#: the saturated U_max = 0 run creeps at 0.1 m/s (see the report): room for it
STUDY_T_MAX = 2500.0


def parametric_overrides(u_max, attractive, saturate) -> list[str]:
    """Table 3.3's case; the unsaturated phase is the thesis's idealized boat, whose
    thrust has no limit (vehicle.accel_max = inf), so the plant does not limit it."""
    ideal = [] if saturate else ["vehicle.accel_max=inf"]
    return [f"stream.u_max={u_max}", f"apf.attractive={attractive}", f"apf.saturate={str(saturate).lower()}",
            f"mission.t_max={STUDY_T_MAX}"] + ideal


def parametric_study(log=None) -> dict:
    """Tables 3.3/3.4: the motorboat APF over U_max x attractive x saturation.

    Returns {(phase, attractive, u_max): (overrides, Result)}."""
    out = {}
    for phase, saturate in PHASES:
        for attractive in ATTRACTIVES:
            for u_max in U_MAX_CASES:
                overrides = parametric_overrides(u_max, attractive, saturate)
                say(log, f"  Table 3.4: {phase}, {attractive}, U_max = {u_max}")
                out[(phase, attractive, u_max)] = (overrides, solve(thesis_scenario(MOTORBOAT, overrides), "apf"))
    return out


#: the Fig. 3.8 case: commanded against actual position
FIG_3_8_CASE = ("phase_1_unsaturated", "gaussian", 10)


def table_3_4(log=None) -> dict:
    """Table 3.4: :func:`parametric_study`'s runs, the motorboat file, the Fig. 3.8 case
    (its scenario and Result), |AB| and the delta-v of one saturated step (accel_max dt)."""
    say(log, "Table 3.4: parametric study (motorboat APF)")
    runs = parametric_study(log=log)
    base = thesis_scenario(MOTORBOAT)
    overrides, fig_result = runs[FIG_3_8_CASE]
    return {"runs": runs, "scenario": base, "fig_3_8": (thesis_scenario(MOTORBOAT, overrides), fig_result),
            "distance": crossing_distance(base), "saturated_step_dv": base.vehicle.accel_max * base.apf.dt}


# ------------------------------------------------------------------ Table 3.5

#: Table 3.5's cases (n, free y), the pseudo-obstacles' repulsion weight and start radius
FIT_CASES = ((3, False), (3, True), (5, False), (5, True))
FIT_MU = 0.2
FIT_RADIUS0 = 10.0


def table_3_5(reference: OCPRun, log=None) -> dict:
    """Pseudo-obstacles fitted so the APF path matches ``reference``'s (the Table 3.1
    full-model OCP).  Returns the scenario, the reference Result, the APF without
    obstacles, and per case {"fit": FitResult (start and end cost, iterations, the
    stopping rule that fired), "scenario": with the obstacles, "result": its APF run};
    plus the fit's mu, start radius and start x, and its stopping rule's constants."""
    sc, ocp = reference.scenario, reference.result
    apf0 = solve(sc, "apf")
    fits = {}
    for n, free_y in FIT_CASES:
        say(log, f"Table 3.5: pseudo-obstacle fit, n = {n}, {'free' if free_y else 'fixed'} y")
        fit = fit_pseudo_obstacles(sc, ocp.trajectory["x"], ocp.trajectory["y"], n=n, free_y=free_y, mu=FIT_MU,
                                   radius0=FIT_RADIUS0)
        fitted = with_obstacles(sc, fit.obstacles, mu=FIT_MU)
        fits[(n, free_y)] = {"fit": fit, "scenario": fitted, "result": solve(fitted, "apf")}
    return {"scenario": sc, "reference": ocp, "apf": apf0, "fits": fits, "mu": FIT_MU, "radius0": FIT_RADIUS0,
            "x_init": 0.5 * (sc.start[0] + sc.goal[0]), "stopping": {"ftol": FTOL, "window": WINDOW, "xtol": XTOL}}


# ------------------------------------------------------------------ Section 3.5

#: the stream of Fig. 3.18's time histories
CONTINUOUS_HISTORY_U_MAX = 5


def section_3_5(log=None) -> dict:
    """Continuous control (Eq. 3.13) on the motorboat over U_max: {u_max: Result} on
    Listing B.3's idealized boat (vehicle.accel_max = inf) and, as ``limited``, on the
    file's boat, whose plant limits the thrust; the Fig. 3.17/3.18 scenario, each
    idealized run's first thrust [m/s^2] and the rest-to-rest bound [s] of the file's
    accel_max."""
    say(log, "Section 3.5: continuous control")
    runs = {u: solve(thesis_scenario(MOTORBOAT, [f"stream.u_max={u}", "vehicle.accel_max=inf"]), "continuous")
            for u in U_MAX_CASES}
    limited = {u: solve(thesis_scenario(MOTORBOAT, [f"stream.u_max={u}"]), "continuous") for u in U_MAX_CASES}
    sc = thesis_scenario(MOTORBOAT, [f"stream.u_max={CONTINUOUS_HISTORY_U_MAX}"])
    first = {u: float(np.hypot(r.controls["accel_x"][0], r.controls["accel_y"][0])) for u, r in runs.items()}
    return {"runs": runs, "limited": limited, "scenario": sc, "history_u_max": CONTINUOUS_HISTORY_U_MAX,
            "first_thrust": first, "bound_s": rest_to_rest_time(sc)}
