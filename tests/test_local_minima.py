"""Local minima of the APF (APFGuidance's stall/oscillation detection and escape).

The stall point and the oscillation are derived here from the potential and the
APF recurrence; the runs only have to land where the analysis says.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import apf_ocp
from apf_ocp.world.potentials import InverseDistanceRepulsive
from apf_ocp.world.vehicles import Motorboat

from conftest import MOTORBOAT_TOML

Q, LAM, GOAL_Y, OBST_Y = 0.01, 200.0, 100.0, 50.0

_RUNS: dict = {}


def obstacle_scenario(escape: bool) -> apf_ocp.Scenario:
    """Start (0, 0), goal (0, 100), phi = 1/2 Q |r - goal|^2 + lam / |r - (0, 50)|."""
    return apf_ocp.Scenario(
        name="local-minimum", current=apf_ocp.Uniform(0.0, 0.0), vehicle=Motorboat(),
        start=(0.0, 0.0), goal=(0.0, GOAL_Y),
        obstacles=(InverseDistanceRepulsive(0.0, OBST_Y, lam=LAM),),
        apf=apf_ocp.APFSettings(gain=1.0, Q=Q, threshold_deg=0.0, escape=escape),
        mission=apf_ocp.Mission(finish="goal", t_max=600.0))


def obstacle_run(escape: bool):
    if escape not in _RUNS:
        sc = obstacle_scenario(escape)
        _RUNS[escape] = (sc, apf_ocp.solve(sc, "apf"))
    return _RUNS[escape]


def stall_point() -> float:
    """On x = 0 below the obstacle, phi(y) = 1/2 Q (y - 100)^2 + lam / (50 - y), so
    dphi/dy = Q (y - 100) + lam / (50 - y)^2: negative at y = 0 (-1 + 0.08), and
    -> +inf as y -> 50, so one root in (0, 50) (d2phi/dy2 = Q + 2 lam/(50 - y)^3 > 0)."""
    g = lambda y: Q * (y - GOAL_Y) + LAM / (OBST_Y - y) ** 2
    assert g(0.0) < 0 < g(OBST_Y - 1e-3)
    return brentq(g, 0.0, OBST_Y - 1e-3, xtol=1e-13)


def final(r):
    return np.array([r.final_state["x"], r.final_state["y"]])


# ------------------------------------------------------------------ stall and escape

def test_without_escape_it_stalls_at_the_derived_equilibrium():
    sc, r = obstacle_run(False)
    y_star = stall_point()
    assert 0.0 < y_star < OBST_Y
    assert r.counters["stalls"] >= 1
    assert r.counters["escape_steps"] == 0
    assert r.status == "not_converged"
    x, y = final(r)
    assert y < OBST_Y
    assert abs(x) < 1e-6
    assert abs(y - y_star) < 0.5
    # it stalled: the law's velocity -gain grad phi is below stall_speed there
    assert r.final_speed < sc.apf.stall_speed


def test_with_escape_it_gets_past_the_obstacle():
    sc, r_stuck = obstacle_run(False)
    _, r = obstacle_run(True)
    assert r.counters["stalls"] >= 1
    assert r.counters["escape_steps"] > 0
    assert final(r)[1] > OBST_Y
    assert r.position_error < r_stuck.position_error
    # the perturbation is across -grad phi: it has to leave the line x = 0 to get round
    assert np.max(np.abs(r.trajectory["x"])) > 1.0


# ------------------------------------------------------------------ oscillation

def oscillation_scenario(dt: float) -> apf_ocp.Scenario:
    return apf_ocp.Scenario(
        name="oscillation", current=apf_ocp.Uniform(0.0, 0.0), vehicle=Motorboat(),
        start=(0.0, 0.0), goal=(0.0, GOAL_Y),
        apf=apf_ocp.APFSettings(gain=100.0, Q=Q, dt=dt, saturate=False, threshold_deg=0.0),
        mission=apf_ocp.Mission(finish="goal", t_max=600.0))


def apf_recurrence(c: float, dt: float) -> np.ndarray:
    """The unsaturated motorboat APF on the line to the goal, e = y - y_goal, v the speed:
    v_{k+1} = v_k + dv_k = -K Q e_k, and with the thrust held, e_{k+1} = e_k + dt (v_k + v_{k+1})/2.
    With c = K Q dt: [e, v]_{k+1} = [[1 - c/2, dt/2], [-c/dt, 0]] [e, v]_k."""
    return np.array([[1.0 - c / 2.0, dt / 2.0], [-c / dt, 0.0]])


def reversal_steps(r) -> np.ndarray:
    """Steps k where the commanded delta-v (thrust * dt, along y here) reverses sign."""
    a = np.asarray(r.controls["accel_y"], float)
    return np.nonzero(a[1:] * a[:-1] < 0)[0] + 1


@pytest.fixture(scope="module")
def oscillating():
    dt = 1.8                                  # c = K Q dt = 100 * 0.01 * 1.8 = 1.8
    sc = oscillation_scenario(dt)
    return sc, apf_ocp.solve(sc, "apf")


def test_large_step_makes_delta_v_alternate(oscillating):
    sc, r = oscillating
    c = sc.apf.gain * Q * sc.apf.dt
    lam = np.linalg.eigvals(apf_recurrence(c, sc.apf.dt))
    # complex pair, |lambda|^2 = det = c/2 < 1 (decays), turning by ~87 deg a step:
    # the sign of e (and of delta-v) flips about every other step
    assert np.all(np.abs(lam.imag) > 0)
    assert np.abs(lam[0]) == pytest.approx(math.sqrt(c / 2.0), rel=1e-12)
    assert 60.0 < abs(math.degrees(np.angle(lam[0]))) < 120.0
    # the run itself: only along x = 0 (1-D), and reversing as the analysis says
    assert np.max(np.abs(r.trajectory["x"])) == 0.0
    rev = reversal_steps(r)
    assert len(rev) >= 3 and np.max(np.diff(rev)) <= 3
    assert r.counters["oscillations"] >= 1


def test_one_oscillation_episode_is_counted_once(oscillating):
    """APFGuidance documents the counters as "counted once per episode".  Here the
    delta-v reverses every 2-3 steps from the first step to the last, so with
    stall_window = 20 the window never holds fewer than 3 reversals once it has 3:
    a single, unbroken episode."""
    sc, r = oscillating
    window = sc.apf.stall_window
    rev = reversal_steps(r)
    first = rev[2]                             # the third reversal opens the episode
    for k in range(first, r.counters["steps"]):
        assert np.count_nonzero((rev <= k) & (k - rev < window)) >= 3
    assert r.counters["oscillations"] == 1


def test_small_step_does_not_oscillate():
    """c = 100 * 0.01 * 0.1 = 0.1: real eigenvalues in (0, 1), the approach is monotone
    (delta-v reverses once, from speeding up to slowing down)."""
    sc = oscillation_scenario(0.1)
    lam = np.linalg.eigvals(apf_recurrence(0.1, 0.1))
    assert np.all(np.abs(lam.imag) == 0) and np.all((lam.real > 0) & (lam.real < 1))
    r = apf_ocp.solve(sc, "apf")
    assert r.status == "converged"
    assert len(reversal_steps(r)) <= 2
    assert r.counters["oscillations"] == 0


# ------------------------------------------------------------------ the control threshold

def test_zero_threshold_disables_the_control_threshold():
    _, r = obstacle_run(False)
    assert r.counters["threshold_holds"] == 0
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=0", "apf.saturate=false", "vehicle.accel_max=inf", "apf.threshold_deg=0"])
    r = apf_ocp.solve(sc, "apf")
    assert r.counters["threshold_holds"] == 0
    # always updating, the thrust keeps acting after the first step
    assert np.max(np.abs(r.controls["accel_y"][1:])) > 0.0


def test_default_threshold_holds_after_the_first_step_on_a_straight_line():
    """U_max = 0: step 1 sets v = -K grad phi exactly (v = 0 before, no saturation), and
    from then on v stays parallel to -grad phi along the straight line A-B, so the
    1e-5 deg threshold holds every later step."""
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=0", "apf.saturate=false", "vehicle.accel_max=inf"])
    assert sc.apf.threshold_deg == 1e-5
    r = apf_ocp.solve(sc, "apf")
    assert r.counters["steps"] > 1
    assert r.counters["threshold_holds"] == r.counters["steps"] - 1
