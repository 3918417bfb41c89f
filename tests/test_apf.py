"""Baseline APF guidance (Listings B.1/B.2): analytic special cases, saturation, an
independent re-simulation of the returned controls, and the sail inversion."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

import apf_ocp
from apf_ocp.guidance.apf import APFGuidance, SailInversion
from apf_ocp.world.vehicles import HeadingBoat

from conftest import MOTORBOAT_TOML, NO_SHRINK, SAILBOAT_TOML, integrate_tight, model_controls

A = np.array([80.0, 0.0])
B = np.array([120.0, 200.0])
L_AB = math.hypot(40.0, 200.0)          # 203.96 m

RUNS = {
    "motor_straight": (MOTORBOAT_TOML, ["stream.u_max=0", "apf.saturate=false", "vehicle.accel_max=inf"]),
    "motor_saturated": (MOTORBOAT_TOML, None),
    "motor_saturated_u10_bars": (MOTORBOAT_TOML, [
        "stream.u_max=10", "vehicle.accel_max=0.3",
        "stream.sandbars=[{xc = 80.0, yc = 40.0, sigma_x = 20.0, sigma_y = 10.0, u_max = 2.0}]"]),
    "sail_thesis": (SAILBOAT_TOML, None),
    "sail_delta_v_drag": (SAILBOAT_TOML, ["apf.sail_solve='delta_v'", "apf.use_drag=true", "mission.t_max=20"]),
}
_CACHE: dict = {}


def run(name):
    if name not in _CACHE:
        path, overrides = RUNS[name]
        sc = apf_ocp.load_scenario(path, overrides)
        _CACHE[name] = (sc, apf_ocp.solve(sc, "apf"))
    return _CACHE[name]


def _model_controls(scenario, result):
    return model_controls(scenario, result)


# ------------------------------------------------------------------ no current, no saturation

def test_straight_to_the_goal_without_current():
    sc, r = run("motor_straight")
    assert r.total_distance == pytest.approx(L_AB, abs=0.01)
    assert r.total_distance == pytest.approx(203.96, abs=0.01)
    assert r.x_distance_from_goal < 0.01
    # every point on the segment A-B
    P = np.c_[r.trajectory["x"], r.trajectory["y"]]
    cross = (P[:, 0] - A[0]) * (B[1] - A[1]) - (P[:, 1] - A[1]) * (B[0] - A[0])
    assert np.max(np.abs(cross)) / L_AB < 1e-9
    assert r.final_state["y"] == pytest.approx(200.0, abs=1e-9)


def test_straight_run_is_listing_b1_by_hand():
    """Step 1: v = 0, so the angle test passes and dv = -K Q (A - B) = 0.2 (B - A); the
    thrust is dv/dt.  Afterwards v is parallel to -grad(phi): the threshold holds the
    velocity, so t_f = dt/2 + |AB| / |dv| (half a step to speed up, then cruise)."""
    sc, r = run("motor_straight")
    dv = 100.0 * 0.002 * (B - A)
    assert r.controls["accel_x"][0] == pytest.approx(dv[0] / 0.1, rel=1e-12)
    assert r.controls["accel_y"][0] == pytest.approx(dv[1] / 0.1, rel=1e-12)
    assert np.allclose(r.controls["accel_x"][1:], 0.0, atol=1e-9)
    assert np.allclose(r.controls["accel_y"][1:], 0.0, atol=1e-9)
    assert r.t_f == pytest.approx(0.05 + L_AB / np.linalg.norm(dv), abs=1e-9)
    assert r.final_speed == pytest.approx(np.linalg.norm(dv), rel=1e-9)
    assert r.counters["threshold_holds"] == r.counters["steps"] - 1


# ------------------------------------------------------------------ saturation

@pytest.mark.parametrize("name", ["motor_saturated", "motor_saturated_u10_bars"])
def test_saturated_controls_never_exceed_accel_max(name):
    sc, r = run(name)
    a_max = sc.vehicle.accel_max
    norms = np.hypot(r.controls["accel_x"], r.controls["accel_y"])
    assert len(norms) > 50
    assert np.all(norms <= a_max + 1e-9)
    # the run is saturation-limited: most steps are at the limit
    assert np.mean(norms > a_max - 1e-9) > 0.5
    assert r.counters["saturated"] > 0


def test_first_saturated_step_by_hand():
    """dv = -K Q (A - B) - 0, clipped to accel_max dt, so the first thrust is accel_max along B - A."""
    sc, r = run("motor_saturated")
    e = (B - A) / L_AB
    assert [r.controls["accel_x"][0], r.controls["accel_y"][0]] == pytest.approx(list(1.0 * e), rel=1e-12)


def test_apf_law_matches_listing_formula_at_a_state():
    """delta-v = -K grad(phi) - v, saturated to accel_max dt (no current knowledge)."""
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["apf.gain=1.5"])
    law = APFGuidance(apf_ocp.compile_model(sc))
    x = np.array([100.0, 50.0, 0.02, 0.03])
    dv = -1.5 * 0.002 * (x[:2] - B) - x[2:]
    dv *= min(1.0, 0.1 / np.linalg.norm(dv))
    np.testing.assert_allclose(law(0.0, x), dv / 0.1, rtol=1e-12)


# ------------------------------------------------------------------ independent re-simulation

RESIM = ["motor_straight", "motor_saturated", "motor_saturated_u10_bars", "sail_thesis", "sail_delta_v_drag"]


def _resimulate(name):
    sc, r = run(name)
    model = apf_ocp.compile_model(sc)
    U = _model_controls(sc, r)
    t = np.asarray(r.controls["t"], float)
    assert len(t) == len(U) + 1
    x = np.array(list(sc.start) + list(sc.mission.start_velocity), float)
    states = [x]
    for k in range(len(U)):
        x = integrate_tight(model, x, U[k], t[k + 1] - t[k])
        states.append(x)
    return sc, r, model, U, t, np.array(states)


@pytest.mark.parametrize("name", RESIM)
def test_resimulated_trajectory_matches_every_full_step(name):
    sc, r, model, U, t, X = _resimulate(name)
    T = np.c_[r.trajectory["x"], r.trajectory["y"], r.trajectory["vx_water"], r.trajectory["vy_water"]]
    assert len(T) == len(X)
    np.testing.assert_allclose(r.trajectory["t"], t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(T[:-1], X[:-1], rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", RESIM)
def test_resimulated_final_state_matches_result(name):
    """Holding each control over its interval of controls['t'] (the last one ends at the
    final time) reproduces the reported final position."""
    sc, r, model, U, t, X = _resimulate(name)
    assert t[-1] == pytest.approx(r.t_f, abs=1e-12)
    assert X[-1, 0] == pytest.approx(r.final_state["x"], abs=1e-6)
    assert X[-1, 1] == pytest.approx(r.final_state["y"], abs=1e-6)


@pytest.mark.parametrize("name", RESIM)
def test_reported_final_ground_velocity(name):
    sc, r = run(name)
    model = apf_ocp.compile_model(sc)
    c = np.asarray(model.current(ca.DM([r.final_state["x"], r.final_state["y"]]), 0.0)).ravel()
    vw = np.array([r.trajectory["vx_water"][-1], r.trajectory["vy_water"][-1]])
    assert [r.final_state["vx"], r.final_state["vy"]] == pytest.approx(list(c + vw), abs=1e-9)


@pytest.mark.parametrize("name", RESIM)
def test_line_finish_ends_at_the_goal_line(name):
    sc, r = run(name)
    # finish = "line": the run stops once y is within finish_tol of the goal's y (a step
    # that crosses the line is ended on it), or else at t_max
    y = np.asarray(r.trajectory["y"])
    assert np.all(y[:-1] < 200.0 - sc.mission.finish_tol)
    if y[-1] >= 200.0 - sc.mission.finish_tol:
        assert y[-1] <= 200.0 + 1e-9
        assert r.t_f <= sc.mission.t_max + 1e-9
    else:
        assert r.t_f == pytest.approx(sc.mission.t_max, abs=1e-9)
        assert "t_max" in r.message


@pytest.mark.parametrize("name", ["motor_straight", "motor_saturated", "motor_saturated_u10_bars", "sail_thesis"])
def test_thesis_runs_reach_the_far_bank(name):
    sc, r = run(name)
    assert r.final_state["y"] >= 200.0 - sc.mission.finish_tol and r.t_f < sc.mission.t_max


# ------------------------------------------------------------------ sailboat

def test_sailboat_run_controls():
    sc, r = run("sail_thesis")
    assert set(r.controls) == {"t", "sail_angle_deg", "drag_y"}
    assert len(r.controls["sail_angle_deg"]) == len(r.controls["t"]) - 1 > 10
    assert np.all(np.asarray(r.controls["drag_y"]) == 0.0)          # use_drag = false
    assert r.counters["sail_solved"] + r.counters["sail_fallback"] == r.counters["steps"]


def test_sailboat_delta_v_mode_respects_bounds():
    sc, r = run("sail_delta_v_drag")
    theta = np.asarray(r.controls["sail_angle_deg"])
    drag = np.asarray(r.controls["drag_y"])
    assert np.all(theta >= 130.0 - 90.0 - 1e-9) and np.all(theta <= 130.0 + 90.0 + 1e-9)
    assert np.all(drag >= -1e-12) and np.all(drag <= 2.0 + 1e-12)


_INV: dict = {}


def _inversion(use_drag):
    if use_drag not in _INV:
        sc = apf_ocp.load_scenario(SAILBOAT_TOML, ["apf.sail_solve='delta_v'",
                                                   f"apf.use_drag={'true' if use_drag else 'false'}"])
        model = apf_ocp.compile_model(sc)
        _INV[use_drag] = (model, SailInversion(model))
    return _INV[use_drag]


def _check_inversion(use_drag, offset_deg, drag, dt, x, y, vx, vy):
    model, inv = _inversion(use_drag)
    inv.previous = None
    theta = math.radians(130.0 + offset_deg)
    state = np.array([x, y, vx, vy])
    target = dt * np.asarray(model.dynamics(ca.DM(state), ca.DM([theta, drag]), 0.0)).ravel()[2:]
    u, solved, _ = inv.solve(state, target, dt)
    achieved = dt * np.asarray(model.dynamics(ca.DM(state), ca.DM(u), 0.0)).ravel()[2:]
    assert solved, (u, target, achieved)
    np.testing.assert_allclose(achieved, target, rtol=0, atol=1e-8)
    lo, hi = model.control_bounds()
    assert lo[0] - 1e-12 <= u[0] <= hi[0] + 1e-12 and lo[1] - 1e-12 <= u[1] <= hi[1] + 1e-12


@settings(max_examples=60, phases=NO_SHRINK)
@given(offset=st.floats(-88.0, 88.0), drag=st.floats(0.0, 2.0), dt=st.sampled_from([0.1, 0.5]),
       x=st.floats(0, 200), y=st.floats(0, 200), vx=st.floats(-10, 10), vy=st.floats(-10, 10))
@example(offset=-87.0, drag=1.9, dt=0.5, x=100.0, y=100.0, vx=0.0, vy=0.0)   # sail near beta - 90 deg
@example(offset=60.0, drag=0.0, dt=0.1, x=100.0, y=100.0, vx=0.0, vy=0.0)    # on the drag bound
@example(offset=-30.0, drag=2.0, dt=0.5, x=100.0, y=100.0, vx=5.0, vy=-5.0)  # on the other drag bound
def test_sail_inversion_recovers_achievable_delta_v_with_drag(offset, drag, dt, x, y, vx, vy):
    _check_inversion(True, offset, drag, dt, x, y, vx, vy)


@settings(max_examples=60, phases=NO_SHRINK)
@given(offset=st.floats(-88.0, 88.0), dt=st.sampled_from([0.1, 0.5]),
       x=st.floats(0, 200), y=st.floats(0, 200), vx=st.floats(-10, 10), vy=st.floats(-10, 10))
def test_sail_inversion_recovers_achievable_delta_v_without_drag(offset, dt, x, y, vx, vy):
    _check_inversion(False, offset, 0.0, dt, x, y, vx, vy)


def test_sail_inversion_simple_case():
    """Boat at rest, sail at beta + 20 deg, drag 0.5: a clearly achievable delta-v."""
    _check_inversion(True, 20.0, 0.5, 0.1, 100.0, 100.0, 0.0, 0.0)


# ------------------------------------------------------------------ errors

def test_apf_needs_a_velocity_state():
    sc = apf_ocp.Scenario(name="hb", current=apf_ocp.Uniform(), vehicle=HeadingBoat(speed=1.0),
                          start=(0.0, 0.0), goal=(10.0, 10.0))
    with pytest.raises(apf_ocp.ScenarioError, match="vehicle"):
        apf_ocp.solve(sc, "apf")


def test_unknown_method_and_option():
    with pytest.raises(apf_ocp.ScenarioError, match="did you mean 'apf'"):
        apf_ocp.solve(str(MOTORBOAT_TOML), "apff")
    with pytest.raises(apf_ocp.ScenarioError, match="bogus"):
        apf_ocp.solve(str(MOTORBOAT_TOML), "apf", bogus=1)
