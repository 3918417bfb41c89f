"""Fields's continuous-control law (Section 3.5, Eq. 3.11-3.14) on the Section 3.2 motorboat.

Expected values are derived here from the equations, not read off a run:

- Eq. 3.13 with Eq. 3.14: phi_v = 1/2 |-grad phi - r'|^2 obeys d(phi_v)/dt = -2 kd phi_v,
  so log(phi_v) falls with slope -2 kd;
- the thrust is r''_desired - J_U r' (r' = v + U(r), r'' = a + J_U r'), with the
  parabolic stream's Jacobian dU/dy = 4 U_max (h - 2 y) / h^2 written out by hand.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import apf_ocp
from apf_ocp.guidance.continuous import continuous_control_function, control_model
from apf_ocp.world.potentials import InverseDistanceRepulsive

from conftest import MOTORBOAT_TOML, SAILBOAT_TOML, parabolic_np

H = 200.0                       # stream width [m]
GOAL = np.array([120.0, 200.0])
Q_CONT = np.eye(2) / 2.5        # Listing B.3's position potential matrix (continuous.Q)

_RUNS: dict = {}


def run(*overrides):
    """The law of Eq. 3.13 on an idealized boat (vehicle.accel_max = inf, as Listing B.3),
    unless the overrides set the limit."""
    if overrides not in _RUNS:
        ideal = [] if any(o.startswith("vehicle.accel_max") for o in overrides) else ["vehicle.accel_max=inf"]
        sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ideal + list(overrides))
        _RUNS[overrides] = (sc, apf_ocp.solve(sc, "continuous"))
    return _RUNS[overrides]


# ------------------------------------------------------------------ capture of the goal

@pytest.mark.parametrize("u_max", [5, 0, 2, 10])
def test_captures_goal_state(u_max):
    sc, r = run() if u_max == 5 else run(f"stream.u_max={u_max}")
    assert sc.current.u_max == u_max
    assert sc.continuous.Q == ((0.4, 0.0), (0.0, 0.4))    # I/2.5, as Listing B.3
    assert r.method == "continuous"
    assert r.status == "converged"
    assert r.position_error < 0.5
    assert r.final_speed < 0.1


def test_law_settings_are_recorded_and_defaults_match_the_thesis():
    sc, r = run()
    cont = r.settings["continuous"]
    assert cont["kd"] == sc.continuous.kd == 3.0
    assert cont["current_knowledge"] == "full"
    assert len(r.extra["phi_v"]) == len(r.controls["accel_x"]) == r.counters["steps"]


# ------------------------------------------------------------------ Eq. 3.14: exponential decay

def _phi_v_from_trajectory(r, n):
    """Eq. 3.11 from the recorded ground velocity and the quadratic potential's gradient
    grad phi = Q (r - goal) (no obstacles), at the n nodes where the law acted."""
    P = np.c_[r.trajectory["x"], r.trajectory["y"]][:n]
    V = np.c_[r.trajectory["vx"], r.trajectory["vy"]][:n]
    e = -(P - GOAL) @ Q_CONT.T - V
    return 0.5 * np.sum(e * e, axis=1)


def _decay_rate(phi_v, dt):
    """Least-squares slope of log(phi_v) against t, over the part well above the floor.

    With the control held for dt (zero-order hold), e = -grad phi - r' does not obey
    e' = -kd e exactly inside a step: e'' ~ -Q a makes e_{k+1} = (1 - kd dt) e_k - Q a dt^2/2,
    so phi_v settles on a floor ~ 1/2 (Q^2 dt |r'| / (2 kd))^2, about 1e-8 phi_v(0) at
    dt = 0.01 s, from where it follows the (slower) position mode instead.  Fitting only
    where phi_v > 1e-4 phi_v(0) stays four decades above that floor.  The hold also biases
    the slope to 2 ln(1 - kd dt)/dt = -2 kd (1 + kd dt/2 + ...): 1.5 % at kd = 3, dt = 0.01.
    """
    phi_v = np.asarray(phi_v, float)
    t = dt * np.arange(len(phi_v))
    keep = phi_v > 1e-4 * phi_v[0]
    # the window is the leading stretch, and long enough to mean something
    assert np.all(keep[:np.count_nonzero(keep)])
    assert np.count_nonzero(keep) >= 50
    slope, _ = np.polyfit(t[keep], np.log(phi_v[keep]), 1)
    return slope


@pytest.mark.parametrize("kd", [3.0, 1.5])
def test_velocity_potential_decays_as_exp_minus_2kd_t(kd):
    dt = 0.01
    sc, r = run("continuous.dt=0.01", f"continuous.kd={kd}")
    assert sc.continuous.dt == dt and sc.continuous.kd == kd
    phi_v = np.asarray(r.extra["phi_v"], float)
    # at the start v = 0 and U(y = 0) = 0, so phi_v(0) = 1/2 |Q (A - B)|^2
    assert phi_v[0] == pytest.approx(0.5 * np.sum((Q_CONT @ (np.array([80.0, 0.0]) - GOAL)) ** 2), rel=1e-12)
    assert np.all(np.diff(phi_v) < 0), "phi_v must decrease monotonically (Eq. 3.14)"
    assert _decay_rate(phi_v, dt) == pytest.approx(-2.0 * kd, rel=0.03)


@pytest.mark.parametrize("kd", [3.0, 1.5])
def test_velocity_potential_from_the_trajectory(kd):
    """The same law checked from the trajectory alone (ground velocity, Q (r - goal))."""
    dt = 0.01
    sc, r = run("continuous.dt=0.01", f"continuous.kd={kd}")
    recorded = np.asarray(r.extra["phi_v"], float)
    own = _phi_v_from_trajectory(r, len(recorded))
    # full knowledge: the law's belief is the truth, so its record is Eq. 3.11 exactly
    np.testing.assert_allclose(own, recorded, rtol=1e-8, atol=1e-12 * recorded[0])
    assert np.all(np.diff(own) < 0)
    assert _decay_rate(own, dt) == pytest.approx(-2.0 * kd, rel=0.03)


# ------------------------------------------------------------------ Eq. 3.13 by hand

def _thrust_np(x, kd, u_max, Q, goal, knowledge=1.0, obstacle=None):
    """Eq. 3.13 minus J_U r' in NumPy: r' = v + U, r''_d = -H r' - kd (grad + r'),
    a = r''_d - J_U r' with J_U = [[0, dU/dy], [0, 0]], dU/dy = 4 U_max (h - 2y)/h^2.
    ``obstacle`` = (xc, yc, lam) adds an inverse-distance term lam / |r - c|."""
    r, v = x[:2], x[2:]
    U = knowledge * parabolic_np(r[1], H, u_max)
    dUdy = knowledge * 4.0 * u_max * (H - 2.0 * r[1]) / H ** 2
    rdot = v + np.array([U, 0.0])
    grad = Q @ (r - goal)
    hess = Q.copy()
    if obstacle is not None:
        xc, yc, lam = obstacle
        d = r - np.array([xc, yc])
        nd = np.linalg.norm(d)
        grad = grad - lam * d / nd ** 3
        hess = hess + lam * (3.0 * np.outer(d, d) / nd ** 5 - np.eye(2) / nd ** 3)
    rddot = -hess @ rdot - kd * (grad + rdot)
    J = np.array([[0.0, dUdy], [0.0, 0.0]])
    a = rddot - J @ rdot
    e = -grad - rdot
    return a, 0.5 * e @ e


@pytest.mark.parametrize("case", ["full", "none", "obstacle"])
def test_thrust_is_eq_3_13_minus_current_jacobian(case):
    overrides = ["stream.u_max=7"]
    if case == "none":
        overrides.append("continuous.current_knowledge='none'")
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, overrides)
    obstacle = None
    if case == "obstacle":
        obstacle = (60.0, 120.0, 500.0)
        sc = sc.replace(obstacles=(InverseDistanceRepulsive(60.0, 120.0, lam=500.0),))
    kd = 2.3
    fn = continuous_control_function(control_model(sc), kd)
    knowledge = 0.0 if case == "none" else 1.0
    rng = np.random.default_rng(20140344)
    for _ in range(8):
        x = np.array([rng.uniform(0, 200), rng.uniform(5, 195), rng.uniform(-5, 5), rng.uniform(-5, 5)])
        a, phi_v = fn(x, 0.0)
        a_np, phi_v_np = _thrust_np(x, kd, 7.0, Q_CONT, GOAL, knowledge, obstacle)
        np.testing.assert_allclose(np.asarray(a).ravel(), a_np, rtol=1e-10, atol=1e-12)
        assert float(phi_v) == pytest.approx(phi_v_np, rel=1e-10, abs=1e-14)


def test_thrust_saturation_keeps_direction():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML)
    model = control_model(sc)
    free = continuous_control_function(model, 3.0)
    clipped = continuous_control_function(model, 3.0, accel_max=1.0)
    x = np.array([80.0, 0.0, 0.0, 0.0])
    a_free = np.asarray(free(x, 0.0)[0]).ravel()
    a_clip = np.asarray(clipped(x, 0.0)[0]).ravel()
    assert np.linalg.norm(a_free) > 1.0
    assert np.linalg.norm(a_clip) == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(a_clip, a_free / np.linalg.norm(a_free), rtol=1e-12)


# ------------------------------------------------------------------ what the law must know

def test_without_current_knowledge_it_captures_worse():
    _, full = run("stream.u_max=10")
    _, blind = run("stream.u_max=10", "continuous.current_knowledge='none'")
    assert blind.settings["continuous"]["current_knowledge"] == "none"
    assert (blind.position_error > full.position_error
            or blind.x_distance_from_goal > full.x_distance_from_goal)


def test_sailboat_is_not_fully_actuated():
    sc = apf_ocp.load_scenario(SAILBOAT_TOML)
    with pytest.raises(apf_ocp.ScenarioError, match="fully actuated"):
        apf_ocp.solve(sc, "continuous")
