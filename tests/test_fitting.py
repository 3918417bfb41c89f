"""Pseudo-obstacle fitting (Section 3.4, Table 3.5) through the differentiable APF rollout."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.ocp import fitting
from apf_ocp.sim.simulate import initial_state

from conftest import MOTORBOAT_TOML, SAILBOAT_TOML

GOAL_X = 120.0
FAR = 1e5          # obstacle centres this far away: the repulsion's gradient is ~ mu Q |r|^2 / d^2 ~ 1e-10


def _states(r):
    return np.array([r.trajectory[k] for k in ("x", "y", "vx_water", "vy_water")])


@pytest.fixture(scope="module")
def sailboat():
    sc = apf_ocp.load_scenario(SAILBOAT_TOML)
    return sc, apf_ocp.solve(sc, "apf")


@pytest.fixture(scope="module")
def sailboat_fit(sailboat):
    sc, _ = sailboat
    ocp = apf_ocp.solve(sc, "ocp")
    assert ocp.status == "converged"
    fit = fitting.fit_pseudo_obstacles(sc, ocp.trajectory["x"], ocp.trajectory["y"], n=3)
    return ocp, fit


# ------------------------------------------------------------------ the rollout is the APF

def test_rollout_reproduces_the_apf_run(sailboat):
    sc, r = sailboat
    assert sc.apf.sail_solve == "thesis"
    # the rollout's sail rule is Listing B.2's fallback; the run must have used only it
    assert r.counters["sail_solved"] == 0 and r.counters["threshold_holds"] == 0
    X = _states(r)
    n = X.shape[1]
    roll = fitting.rollout_function(sc, 3, n - 1)
    p = np.ravel([[1.0, FAR, y] for y in (0.0, 100.0, 200.0)])
    Xr = np.asarray(roll(initial_state(sc), p))
    assert Xr.shape == (4, n)
    # every step before the last (the APF ends that one on the far bank)
    np.testing.assert_allclose(Xr[:2, : n - 1], X[:2, : n - 1], rtol=0, atol=1e-7)
    np.testing.assert_allclose(Xr[2:, : n - 1], X[2:, : n - 1], rtol=0, atol=1e-7)
    # the last full step goes past the bank, where the APF's run was cut
    assert Xr[1, n - 1] >= X[1, n - 1]


def test_rollout_reproduces_the_motorboat_apf_run():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["apf.saturate=false", "vehicle.accel_max=inf"])
    r = apf_ocp.solve(sc, "apf")
    assert r.counters["threshold_holds"] == 0
    X = _states(r)
    n = X.shape[1]
    Xr = np.asarray(fitting.rollout_function(sc, 1, n - 1)(initial_state(sc), [1.0, FAR, 0.0]))
    np.testing.assert_allclose(Xr[:2, : n - 1], X[:2, : n - 1], rtol=0, atol=1e-7)


def test_rollout_reproduces_the_still_water_motorboat_apf_run():
    """Listing B.1's control threshold (pot_ang, apf.threshold_deg) is part of the law the
    rollout stands for.  In still water the APF's first step sets v = -K grad phi (no
    saturation) and then v stays parallel to -grad phi along A-B, so the threshold holds
    every later step and the boat cruises at 0.2 |AB| = 40.8 m/s (test_apf checks it).
    A rollout of that APF has to do the same."""
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=0", "apf.saturate=false", "vehicle.accel_max=inf"])
    r = apf_ocp.solve(sc, "apf")
    assert r.counters["threshold_holds"] == r.counters["steps"] - 1
    X = _states(r)
    n = X.shape[1]
    Xr = np.asarray(fitting.rollout_function(sc, 1, n - 1)(initial_state(sc), [1.0, FAR, 0.0]))
    np.testing.assert_allclose(Xr[:2, : n - 1], X[:2, : n - 1], rtol=0, atol=1e-7)


def test_rollout_derivative_matches_central_differences(sailboat):
    sc, r = sailboat
    x, y = np.asarray(r.trajectory["x"]), np.asarray(r.trajectory["y"])
    n = len(x) - 1
    # an obstacle of radius 10 centred 20 m beside the path at mid-stream: outside it, but close
    p0 = np.array([10.0, np.interp(100.0, y, x) + 20.0, 100.0])
    roll = fitting.rollout_function(sc, 1, n - 1)
    P = ca.MX.sym("p", 3)
    end = roll(ca.DM(initial_state(sc)), P)[:2, -1]
    F = ca.Function("end", [P], [end])
    J = np.asarray(ca.Function("J", [P], [ca.jacobian(end, P)])(p0))
    # it matters: moving the obstacle moves the crossing by more than a metre per metre
    moved = np.asarray(F(p0)).ravel() - np.asarray(roll(initial_state(sc), [1.0, FAR, 100.0])[:2, -1]).ravel()
    assert np.linalg.norm(moved) > 1.0
    assert np.max(np.abs(J)) > 0.1
    h = 1e-4
    fd = np.column_stack([(np.asarray(F(p0 + h * e)) - np.asarray(F(p0 - h * e))).ravel() / (2 * h)
                          for e in np.eye(3)])
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-7)


# ------------------------------------------------------------------ Table 3.5's fit

def _cost_at(sc, ocp, fit, n, free_y):
    """The matching cost of ``fit``'s obstacles, evaluated afresh [m^2]."""
    nlp = fitting.fit_nlp(sc, ocp.trajectory["x"], ocp.trajectory["y"], n=n, free_y=free_y)
    z = np.ravel([o if free_y else o[:2] for o in fit.obstacles])
    return float(ca.Function("cost", [nlp.z], [nlp.cost])(z))


def test_fit_n3_fixed_y_halves_the_cost_and_converges(sailboat, sailboat_fit):
    """Table 3.5's n = 3 fixed-y fit: at most half its start cost, stopped by a
    convergence rule (not the iteration cap), and the cost it reports is its obstacles'."""
    sc, _ = sailboat
    ocp, fit = sailboat_fit
    assert fit.free_y is False
    assert fit.cost <= 0.5 * fit.initial_cost
    assert fit.stop in fitting.CONVERGED and fit.success
    assert len(fit.obstacles) == 3
    radii = np.array([o[0] for o in fit.obstacles])
    assert np.all(radii >= 1.0) and np.all(radii <= 50.0)
    assert [o[2] for o in fit.obstacles] == [0.0, 100.0, 200.0]  # fixed y: linspace's exact values
    assert _cost_at(sc, ocp, fit, 3, False) == pytest.approx(fit.cost, rel=1e-9)
    d = fit.to_dict()
    assert d["obstacles"] == [list(map(float, o)) for o in fit.obstacles]
    assert (d["stop"], d["iterations"], d["initial_cost"]) == (fit.stop, fit.iterations, fit.initial_cost)


def test_fit_starts_feasible_and_never_ends_worse(sailboat, sailboat_fit):
    """The start is a valid fit (the path clears every obstacle) and its cost is the one
    reported; capped at 0 or 3 steps the fit returns no worse than that start, and says
    the cap stopped it."""
    sc, _ = sailboat
    ocp, fit = sailboat_fit
    nlp = fitting.fit_nlp(sc, ocp.trajectory["x"], ocp.trajectory["y"], n=3)
    z0 = fitting.feasible_start(nlp)
    assert float(ca.mmin(ca.Function("g", [nlp.z], [nlp.g])(z0))) >= 0
    assert float(ca.Function("cost", [nlp.z], [nlp.cost])(z0)) == pytest.approx(fit.initial_cost, rel=1e-9)
    for cap in (0, 3):
        capped = fitting.fit_pseudo_obstacles(sc, ocp.trajectory["x"], ocp.trajectory["y"], n=3, max_iter=cap)
        assert capped.initial_cost == pytest.approx(fit.initial_cost, rel=1e-9)
        assert capped.cost <= capped.initial_cost
        assert (capped.stop, capped.success, capped.iterations) == ("iteration_cap", False, cap)
    assert capped.cost < capped.initial_cost  # three feasible descent steps


def test_fit_is_the_same_when_the_reference_moves_by_an_ulp(sailboat, sailboat_fit):
    """Another CPU's SIMD paths change the reference path in its last bits; a pytest
    process cannot switch them (tools/test-other-cpus runs the suite each way), so this
    moves every reference x by one ulp: the fit must end at the same cost, to its
    stopping tolerance FTOL, and the same obstacles to a millimetre."""
    sc, _ = sailboat
    ocp, fit = sailboat_fit
    moved_x = np.nextafter(np.asarray(ocp.trajectory["x"]), np.inf)
    again = fitting.fit_pseudo_obstacles(sc, moved_x, ocp.trajectory["y"], n=3)
    assert again.stop in fitting.CONVERGED
    assert again.cost == pytest.approx(fit.cost, rel=fitting.FTOL)
    np.testing.assert_allclose(np.array(again.obstacles), np.array(fit.obstacles), rtol=0, atol=1e-3)


def test_fit_n3_free_y_halves_the_cost_and_converges(sailboat, sailboat_fit):
    sc, _ = sailboat
    ocp, _ = sailboat_fit
    fit = fitting.fit_pseudo_obstacles(sc, ocp.trajectory["x"], ocp.trajectory["y"], n=3, free_y=True)
    assert fit.free_y is True
    assert fit.cost <= 0.5 * fit.initial_cost
    assert fit.stop in fitting.CONVERGED and fit.success
    assert _cost_at(sc, ocp, fit, 3, True) == pytest.approx(fit.cost, rel=1e-9)
    for radius, _, y in fit.obstacles:
        assert 1.0 <= radius <= 50.0 and -50.0 <= y <= 250.0


def test_fitted_obstacles_steer_the_apf_towards_the_goal(sailboat, sailboat_fit):
    sc, plain = sailboat
    _, fit = sailboat_fit
    shaped_sc = fitting.with_obstacles(sc, fit.obstacles)
    assert len(shaped_sc.obstacles) == len(sc.obstacles) + 3
    shaped = apf_ocp.solve(shaped_sc, "apf")
    assert shaped.final_state["y"] == pytest.approx(200.0, abs=sc.mission.finish_tol)
    assert abs(shaped.final_state["x"] - GOAL_X) < abs(plain.final_state["x"] - GOAL_X)
    # the path stays outside every pseudo-obstacle (the fit's constraint)
    P = np.c_[shaped.trajectory["x"], shaped.trajectory["y"]]
    for radius, xc, yc in fit.obstacles:
        assert np.min(np.hypot(P[:, 0] - xc, P[:, 1] - yc)) > radius


def _line_mismatch(r, start, goal):
    """Mean squared x-offset of an APF path from the straight line start-goal, at its nodes."""
    x, y = np.asarray(r.trajectory["x"]), np.asarray(r.trajectory["y"])
    x_line = start[0] + (goal[0] - start[0]) * (y - start[1]) / (goal[1] - start[1])
    return float(np.mean((x - x_line) ** 2))


def test_motorboat_fit_does_not_make_the_match_worse():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["apf.saturate=false", "vehicle.accel_max=inf"])
    ref_y = np.linspace(sc.start[1], sc.goal[1], 11)
    ref_x = np.interp(ref_y, [sc.start[1], sc.goal[1]], [sc.start[0], sc.goal[0]])
    fit = fitting.fit_pseudo_obstacles(sc, ref_x, ref_y, n=3, max_iter=20)
    assert fit.cost <= fit.initial_cost
    assert all(1.0 - 1e-6 <= o[0] <= 50.0 + 1e-6 for o in fit.obstacles)
    plain = apf_ocp.solve(sc, "apf")
    shaped = apf_ocp.solve(fitting.with_obstacles(sc, fit.obstacles), "apf")
    assert _line_mismatch(shaped, sc.start, sc.goal) <= _line_mismatch(plain, sc.start, sc.goal)


def test_delta_v_sail_rule_is_rejected():
    sc = apf_ocp.load_scenario(SAILBOAT_TOML, ["apf.sail_solve='delta_v'"])
    with pytest.raises(apf_ocp.ScenarioError, match="sail_solve"):
        fitting.rollout_function(sc, 3, 10)
    with pytest.raises(apf_ocp.ScenarioError):
        fitting.fit_pseudo_obstacles(sc, [80.0, 120.0], [0.0, 200.0], n=3, steps=10)
