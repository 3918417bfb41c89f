"""The thesis's studies as plain functions returning Results (Chapter 3).

Each study runs scenario files from ``problems/thesis`` with overrides, so every
number in the report can be re-run from the CLI with the same ``--set`` keys.
"""
from __future__ import annotations

from .api import solve
from .scenario import load_scenario


def thesis_file(name: str) -> str:
    from .report import problem_path
    return problem_path(f"thesis/{name}")


#: Table 3.3: U_max cases, attractive potentials and the two phases
U_MAX_CASES = (0, 2, 5, 10)
ATTRACTIVES = ("gaussian", "quadratic")
PHASES = (("phase_1_unsaturated", False), ("phase_2_saturated", True))
#: the saturated U_max = 0 run creeps at 0.1 m/s (see the report): room for it
STUDY_T_MAX = 2500.0


def parametric_overrides(u_max, attractive, saturate) -> list[str]:
    return [f"stream.u_max={u_max}", f"apf.attractive={attractive}", f"apf.saturate={str(saturate).lower()}",
            f"mission.t_max={STUDY_T_MAX}"]


def parametric_study(log=None) -> dict:
    """Tables 3.3/3.4: the motorboat APF over U_max x attractive x saturation.

    Returns {(phase, attractive, u_max): (overrides, Result)}."""
    path = thesis_file("motorboat.toml")
    out = {}
    for phase, saturate in PHASES:
        for attractive in ATTRACTIVES:
            for u_max in U_MAX_CASES:
                overrides = parametric_overrides(u_max, attractive, saturate)
                if log:
                    log(f"  Table 3.4: {phase}, {attractive}, U_max = {u_max}")
                out[(phase, attractive, u_max)] = (overrides, solve(load_scenario(path, overrides), "apf"))
    return out


#: Listing B.2 scales the sandbars with the stream: U_sbar,max = (0.2, 0.25, 0.1) U_max
SANDBAR_FRACTIONS = (0.2, 0.25, 0.1)


def sailboat_overrides(u_max) -> list[str]:
    """Overrides of the Table 3.1 sailboat file for a stream of peak ``u_max``, with
    the sandbars scaled as Listing B.2 scales them (Table 4.3's cases)."""
    from .scenario import read_toml
    bars = read_toml(thesis_file("sailboat_table_3_1.toml"))["stream"]["sandbars"]
    items = ", ".join(
        "{" + ", ".join(f"{k} = {float(b[k])!r}" for k in ("xc", "yc", "sigma_x", "sigma_y"))
        + f", u_max = {f * u_max!r}" + "}" for b, f in zip(bars, SANDBAR_FRACTIONS))
    return [f"stream.u_max={u_max}", f"stream.sandbars=[{items}]"]


def sailboat_apf_study(log=None) -> dict:
    """The APF rows of Table 4.3: Listing B.2 over U_max (sandbars scaled with it)."""
    path = thesis_file("sailboat_table_3_1.toml")
    out = {}
    for u_max in U_MAX_CASES:
        if log:
            log(f"  Table 4.3: sailboat APF, U_max = {u_max}")
        overrides = sailboat_overrides(u_max)
        out[u_max] = (overrides, solve(load_scenario(path, overrides), "apf"))
    return out
