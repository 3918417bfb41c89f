"""The thesis's studies (apf_ocp.studies): Tables 3.3/3.4 and the APF rows of Table 4.3."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import apf_ocp
from apf_ocp.world import fields as F
from apf_ocp import studies

from conftest import MOTORBOAT_TOML, SAILBOAT_TOML, load_toml

L_AB = math.hypot(120.0 - 80.0, 200.0 - 0.0)      # |AB| = 203.96 m
TABLES = json.loads((Path(apf_ocp.__file__).parent / "data" / "thesis_tables.json").read_text())


def motorboat(u_max, attractive, saturate):
    return apf_ocp.load_scenario(studies.thesis_file("motorboat.toml"),
                                 studies.parametric_overrides(u_max, attractive, saturate))


# ------------------------------------------------------------------ Tables 3.3 / 3.4

def test_thesis_files_are_the_repository_files():
    assert Path(studies.thesis_file("motorboat.toml")).resolve() == MOTORBOAT_TOML.resolve()
    assert Path(studies.thesis_file("sailboat_table_3_1.toml")).resolve() == SAILBOAT_TOML.resolve()


def test_study_grid_is_table_3_3():
    cond = TABLES["table_3_3_parametric_conditions"]
    assert list(studies.U_MAX_CASES) == cond["u_max_cases"]
    assert set(studies.ATTRACTIVES) == {"gaussian", "quadratic"}
    assert dict(studies.PHASES) == {"phase_1_unsaturated": False, "phase_2_saturated": True}


@pytest.mark.parametrize("u_max", [0, 2, 5, 10])
@pytest.mark.parametrize("attractive", ["gaussian", "quadratic"])
@pytest.mark.parametrize("saturate", [False, True])
def test_parametric_overrides_build_the_right_scenario(u_max, attractive, saturate):
    sc = motorboat(u_max, attractive, saturate)
    assert isinstance(sc.current, F.ParabolicStream)
    assert sc.current.u_max == u_max
    assert sc.apf.attractive == attractive
    assert sc.apf.saturate is saturate
    assert sc.mission.t_max == studies.STUDY_T_MAX
    # everything else is the file's
    data = load_toml(MOTORBOAT_TOML)
    assert sc.apf.gain == data["apf"]["gain"] and sc.apf.dt == data["apf"]["dt"]
    # the unsaturated phase is the thesis's idealized boat: no thrust limit in the plant either
    assert sc.vehicle.accel_max == (data["vehicle"]["accel_max"] if saturate else math.inf)
    assert sc.start == tuple(data["mission"]["start"]) and sc.goal == tuple(data["mission"]["goal"])
    cls = {"gaussian": apf_ocp.world.potentials.GaussianAttractive, "quadratic": apf_ocp.world.potentials.QuadraticAttractive}
    assert isinstance(sc.potential().terms[0], cls[attractive])


def test_unsaturated_still_water_quadratic_goes_straight():
    r = apf_ocp.solve(motorboat(0, "quadratic", False), "apf")
    assert r.total_distance == pytest.approx(L_AB, abs=1e-2)
    assert r.x_distance_from_goal < 0.01
    assert r.final_state["y"] == pytest.approx(200.0, abs=1e-9)


def test_saturated_strong_stream_quadratic_misses_the_goal():
    r = apf_ocp.solve(motorboat(10, "quadratic", True), "apf")
    assert r.x_distance_from_goal > 20.0
    assert r.status == "not_converged"
    assert r.counters["saturated"] > 0


def test_saturated_still_water_transit_time():
    """Step 1 (v = 0): delta-v = -K Q (A - B) = 0.2 (B - A), |.| = 40.8 m/s, clipped to
    accel_max dt = 0.1 m/s along A-B: the thrust accel_max for dt covers accel_max dt^2/2.
    Afterwards v is parallel to -grad phi, the threshold holds every step and the boat
    cruises at accel_max dt.  So t_f = dt/2 + s/(accel_max dt) for the path length s.
    The run ends when y comes within finish_tol of the far bank, i.e. after
    s = |AB| (1 - finish_tol/200) up to one cruise step, so t_f is that within a step."""
    sc = motorboat(0, "quadratic", True)
    dt, a_max, tol = sc.apf.dt, sc.vehicle.accel_max, sc.mission.finish_tol
    r = apf_ocp.solve(sc, "apf")
    assert r.counters["saturated"] == 1
    assert r.counters["threshold_holds"] == r.counters["steps"] - 1
    cruise = a_max * dt
    s_finish = L_AB * (1.0 - tol / (sc.goal[1] - sc.start[1]))
    assert abs(r.t_f - (dt / 2 + s_finish / cruise)) <= dt
    # and exactly, for the distance it did travel
    assert r.t_f == pytest.approx(dt / 2 + r.total_distance / cruise, abs=1e-6)
    assert r.final_speed == pytest.approx(cruise, rel=1e-9)


# ------------------------------------------------------------------ Table 4.3 (sailboat APF)

@pytest.mark.parametrize("u_max", [0, 2, 5, 10])
def test_sailboat_overrides_scale_the_sandbars(u_max):
    sc = apf_ocp.load_scenario(SAILBOAT_TOML, studies.sailboat_overrides(u_max))
    bars_file = load_toml(SAILBOAT_TOML)["stream"]["sandbars"]
    assert isinstance(sc.current, F.SumField)
    parabolic, *bars = sc.current.parts
    assert isinstance(parabolic, F.ParabolicStream) and parabolic.u_max == u_max
    assert len(bars) == 3
    for bar, ref, frac in zip(bars, bars_file, (0.2, 0.25, 0.1)):
        assert isinstance(bar, F.Sandbar)
        assert bar.u_max == pytest.approx(frac * u_max, rel=1e-15, abs=0)
        assert (bar.xc, bar.yc, bar.sigma_x, bar.sigma_y) == (ref["xc"], ref["yc"], ref["sigma_x"], ref["sigma_y"])
    # at the file's own U_max = 10 the overrides reproduce Table 3.1's sandbars
    if u_max == 10:
        assert [b.u_max for b in bars] == pytest.approx([b["u_max"] for b in bars_file])


@pytest.fixture(scope="module")
def sailboat_study():
    return studies.sailboat_apf_study()


def _table_4_3_apf():
    return {row["u_max"]: row for row in TABLES["table_4_3_sailboat"] if row["method"] == "quadratic APF"}


def test_sailboat_study_still_water_is_a_straight_line(sailboat_study):
    assert set(sailboat_study) == set(studies.U_MAX_CASES)
    overrides, r = sailboat_study[0]
    assert overrides == studies.sailboat_overrides(0)
    assert r.total_distance == pytest.approx(L_AB, abs=1e-2)
    assert r.total_distance == pytest.approx(_table_4_3_apf()[0]["total_distance"], abs=1e-2)
    assert r.x_distance_from_goal < 0.01


@pytest.mark.parametrize("u_max", [0, 2, 5, 10])
def test_sailboat_study_matches_table_4_3(sailboat_study, u_max):
    row = _table_4_3_apf()[u_max]
    _, r = sailboat_study[u_max]
    assert r.final_state["y"] == pytest.approx(200.0, abs=0.1)
    assert abs(r.t_f - row["t_f"]) <= 0.5
    assert abs(r.x_distance_from_goal - row["x_distance_from_goal"]) <= 2.0


def test_sailboat_x_distance_grows_with_the_stream(sailboat_study):
    x = [sailboat_study[u][1].x_distance_from_goal for u in studies.U_MAX_CASES]
    assert np.all(np.diff(x) > 0)
