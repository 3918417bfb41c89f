"""Chapter 4 studies: the RH-APF hybrid over horizon and step (Table 4.1), beside the
APFs and the OCP on the saturated motorboat (Table 4.2) and on the sailboat (Table 4.3).

As in Chapter 3, each study runs the thesis's scenario files with ``--set``-style
overrides and returns Results and the numbers its table needs.
"""
from __future__ import annotations

import numpy as np

from ..resources import thesis_file, thesis_tables
from ..scenario.scenario_file import read_toml
from .chapter3 import U_MAX_CASES
from .common import MOTORBOAT, SAILBOAT, crossing_distance, rest_to_rest_time, say, solve
from .common import thesis_scenario as scenario_file

#: the thesis's Chapter 4 law, which Tables 4.1-4.3 study: the APF terminal, a full solve every
#: update, no rate limit (the package's default hybrid is the time-to-go one: docs/hybrid.md)
CHAPTER_4_LAW = ("hybrid.terminal=apf", "hybrid.scheme=full", "hybrid.rate_limit=0")


def thesis_scenario(name: str, overrides=()):
    """A thesis file with the Chapter 4 law pinned (CHAPTER_4_LAW), then ``overrides``."""
    return scenario_file(name, [*CHAPTER_4_LAW, *overrides])

# ------------------------------------------------------------------ Table 4.1

#: Table 4.1's case: the saturated motorboat at U_max = 5
TABLE_4_1_U_MAX = 5
#: the thesis's choice of RH step delta [s], whose rows --quick keeps
THESIS_STEP = 0.5


def horizon_step_cases(quick: bool = False) -> list[tuple]:
    """Table 4.1's (delta, h) grid, in the thesis's order; quick: the delta = 0.5 s rows
    and each delta's shortest horizon (h = delta)."""
    rows = thesis_tables()["table_4_1_rh_apf_horizon_and_step"]["rows"]
    if quick:
        rows = [r for r in rows if r["delta"] == THESIS_STEP or r["h"] == r["delta"]]
    return [(r["delta"], r["h"]) for r in rows]


def table_4_1(quick: bool = False, log=None) -> dict:
    """The hybrid at U_max = 5 over step delta and horizon h: {(delta, h): Result}, and
    the scenario (the file at that U_max)."""
    base = [f"stream.u_max={TABLE_4_1_U_MAX}"]
    runs = {}
    for d, h in horizon_step_cases(quick):
        say(log, f"Table 4.1: hybrid, delta = {d}, h = {h}")
        runs[(d, h)] = solve(thesis_scenario(MOTORBOAT, base + [f"hybrid.step={d}", f"hybrid.horizon={h}"]),
                             "hybrid")
    return {"u_max": TABLE_4_1_U_MAX, "scenario": thesis_scenario(MOTORBOAT, base), "runs": runs}


# ------------------------------------------------------------------ Table 4.2

#: nodes of Table 4.2's reference OCP
TABLE_4_2_OCP_NODES = 60
#: Listing B.8's formulation, as the thesis ran it (planner without the current), on its
#: idealized boat: the plant does not limit the thrust, so the accelerations it needs show
THESIS_FORMULATION = ("hybrid.formulation=thesis", "hybrid.dt=0.1", "hybrid.horizon=1.5",
                      "hybrid.current_knowledge=none", "vehicle.accel_max=inf")
#: the APF rows' room (the saturated U_max = 0 run creeps)
APF_T_MAX = 2500


def motorboat_hybrid_study(log=None) -> dict:
    """Table 4.2's runs per U_max: {u_max: {"ocp", "hybrid", "hybrid_none" (planner
    ignores the current), "thesis" (Listing B.8), "gaussian", "quadratic" (APFs)}}."""
    out = {}
    for u in U_MAX_CASES:
        say(log, f"Table 4.2: U_max = {u}: OCP, hybrid (sound, thesis), APFs")
        base = [f"stream.u_max={u}"]
        out[u] = {
            "ocp": solve(thesis_scenario(MOTORBOAT, base + [f"ocp.nodes={TABLE_4_2_OCP_NODES}"]), "ocp"),
            "hybrid": solve(thesis_scenario(MOTORBOAT, base), "hybrid"),
            "hybrid_none": solve(thesis_scenario(MOTORBOAT, base + ["hybrid.current_knowledge=none"]), "hybrid"),
            "thesis": solve(thesis_scenario(MOTORBOAT, base + list(THESIS_FORMULATION)), "hybrid"),
            "gaussian": solve(thesis_scenario(MOTORBOAT, base + ["apf.attractive=gaussian",
                                                                 f"mission.t_max={APF_T_MAX}"]), "apf"),
            "quadratic": solve(thesis_scenario(MOTORBOAT, base + [f"mission.t_max={APF_T_MAX}"]), "apf"),
        }
    return out


def table_4_2(log=None) -> dict:
    """:func:`motorboat_hybrid_study`'s runs, the motorboat file and its Listing B.8
    variant, the reference OCP's nodes, |AB|, the rest-to-rest bound 2 sqrt(d / a) [s]
    and the thesis formulation's largest |a| [m/s^2] per U_max."""
    runs = motorboat_hybrid_study(log)
    sc = thesis_scenario(MOTORBOAT)
    max_accel = {u: float(np.max(np.hypot(rr["thesis"].controls["accel_x"], rr["thesis"].controls["accel_y"])))
                 for u, rr in runs.items()}
    return {"runs": runs, "scenario": sc, "thesis_scenario": thesis_scenario(MOTORBOAT, THESIS_FORMULATION),
            "ocp_nodes": TABLE_4_2_OCP_NODES, "distance": crossing_distance(sc), "bound_s": rest_to_rest_time(sc),
            "thesis_max_accel": max_accel}


# ------------------------------------------------------------------ Table 4.3

#: Listing B.2 scales the sandbars with the stream: U_sbar,max = (0.2, 0.25, 0.1) U_max
SANDBAR_FRACTIONS = (0.2, 0.25, 0.1)
#: the hybrid run that goes on to B instead of ending at the far bank
RUN_TO_GOAL = ("mission.finish=goal", "mission.t_max=120")


def sailboat_overrides(u_max) -> list[str]:
    """Overrides of the Table 3.1 sailboat file for a stream of peak ``u_max``, with
    the sandbars scaled as Listing B.2 scales them (Table 4.3's cases)."""
    bars = read_toml(thesis_file(SAILBOAT))["stream"]["sandbars"]
    items = ", ".join(
        "{" + ", ".join(f"{k} = {float(b[k])!r}" for k in ("xc", "yc", "sigma_x", "sigma_y"))
        + f", u_max = {f * u_max!r}" + "}" for b, f in zip(bars, SANDBAR_FRACTIONS))
    return [f"stream.u_max={u_max}", f"stream.sandbars=[{items}]"]


def sailboat_apf_study(log=None) -> dict:
    """The APF rows of Table 4.3: Listing B.2 over U_max (sandbars scaled with it).

    Returns {u_max: (overrides, Result)}."""
    out = {}
    for u_max in U_MAX_CASES:
        say(log, f"  Table 4.3: sailboat APF, U_max = {u_max}")
        overrides = sailboat_overrides(u_max)
        out[u_max] = (overrides, solve(thesis_scenario(SAILBOAT, overrides), "apf"))
    return out


def sailboat_hybrid_study(log=None) -> dict:
    """Table 4.3's OCP and hybrid runs per U_max: {u_max: {"ocp", "hybrid" (the run
    ends at the far bank), "hybrid_goal" (it runs on to B)}}."""
    out = {}
    for u in U_MAX_CASES:
        say(log, f"  Table 4.3: sailboat OCP and hybrid, U_max = {u}")
        ov = sailboat_overrides(u)
        out[u] = {"ocp": solve(thesis_scenario(SAILBOAT, ov), "ocp"),
                  "hybrid": solve(thesis_scenario(SAILBOAT, ov), "hybrid"),
                  "hybrid_goal": solve(thesis_scenario(SAILBOAT, ov + list(RUN_TO_GOAL)), "hybrid")}
    return out


def table_4_3(log=None) -> dict:
    """Table 4.3: {"apf": :func:`sailboat_apf_study`, "hybrid": :func:`sailboat_hybrid_study`},
    the sailboat file, the sandbar fractions and the scenario of the run on to B."""
    say(log, "Table 4.3: sailboat APF and hybrid")
    return {"apf": sailboat_apf_study(log), "hybrid": sailboat_hybrid_study(log),
            "scenario": thesis_scenario(SAILBOAT), "sandbar_fractions": SANDBAR_FRACTIONS,
            "goal_scenario": thesis_scenario(SAILBOAT, RUN_TO_GOAL)}
