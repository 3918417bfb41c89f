"""The RH-APF hybrid (Chapter 4, Listing B.8): capture within the physical bound, an
independent re-simulation of the applied controls, the APF fallback, the two limits of
the horizon (h -> 0: the saturated APF; h -> t_f: the OCP), planner knowledge, the
thesis formulation's flaw, the sailboat, and bad input.

Physical bound used throughout (motorboat, |a| <= a_max = 1 m/s^2, rest at the start).
Along any fixed unit direction e, s(t) = e.(r(t) - r(0)) has |s''| <= a_max when the
current has no component along e (or there is none), so s'(t) <= a_max t and, ending at
s'(T) <= w, s'(t) <= w + a_max (T - t).  Hence

    L = s(T) <= int_0^T min(a t, w + a (T - t)) dt = a t*^2 - w^2 / (2 a),  t* = (T + w/a)/2,

i.e. T >= 2 sqrt(L/a + w^2/(2 a^2)) - w/a.  Rest-to-rest (w = 0): T >= 2 sqrt(L/a), the
bang-bang time.  No current: e along A->B, L = |AB| = sqrt(40^2 + 200^2).  A current along
x only (the parabolic stream, V = 0): e = y, L = 200, whatever the current does to x.
A closed-loop run may stop up to goal_tol from B at up to speed_tol, so for it the bound is
applied with its actual final displacement L and final speed w (at most ~0.5 s below the
rest-to-rest bound); the OCP is rest-to-rest and gets the w = 0 bound itself.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import apf_ocp
from apf_ocp import ScenarioError
from apf_ocp.guidance.hybrid import SoundRH
from apf_ocp.sim.simulate import initial_state
from apf_ocp.studies import sailboat_overrides

from conftest import MOTORBOAT_TOML, ROOT, SAILBOAT_TOML, integrate_tight, model_controls

A = np.array([80.0, 0.0])
B = np.array([120.0, 200.0])
L_AB = math.hypot(40.0, 200.0)  # 203.96 m
A_MAX = 1.0                     # motorboat.toml: vehicle.accel_max
TIGHT = 1e-6                    # slack on the thrust-norm path constraint (IPOPT's constraint tolerance)

_CACHE: dict = {}


#: this file studies the thesis's Chapter 4 law (the package's default hybrid: test_time_to_go.py,
#: test_rate_limit.py, test_terminal_islands.py)
CHAPTER_4 = ("hybrid.terminal='apf'", "hybrid.scheme='full'", "hybrid.rate_limit=0")


def run(path, overrides, method="hybrid"):
    key = (str(path), tuple(overrides), method)
    if key not in _CACHE:
        sc = apf_ocp.load_scenario(path, [*CHAPTER_4, *overrides])
        _CACHE[key] = (sc, apf_ocp.solve(sc, method))
    return _CACHE[key]


def motor(u_max, *extra, method="hybrid"):
    return run(MOTORBOAT_TOML, (f"stream.u_max={u_max}",) + tuple(extra), method)


def thrust(result):
    return np.c_[result.controls["accel_x"], result.controls["accel_y"]]


def min_time(L, w=0.0, a=A_MAX):
    """The lower bound on T derived in the module docstring (from rest, |s''| <= a,
    covering L and ending at speed <= w)."""
    return 2.0 * math.sqrt(L / a + w * w / (2.0 * a * a)) - w / a


def final_xy(result):
    return np.array([result.final_state["x"], result.final_state["y"]])


# ------------------------------------------------------------------ 1. capture and the physical bound

def test_min_time_bound_formula():
    """The bound itself: rest-to-rest it is the bang-bang time 2 sqrt(L/a) (half the way
    accelerating: L/2 = a t^2/2); and it is exactly the time of accelerate-then-brake to w."""
    assert min_time(L_AB) == pytest.approx(2.0 * math.sqrt(L_AB), rel=1e-15)
    assert min_time(200.0) == pytest.approx(2.0 * math.sqrt(200.0), rel=1e-15)
    L, w, a = 50.0, 2.0, 0.5
    v_peak = math.sqrt(a * L + w * w / 2)      # a L = v_p^2/2 + (v_p^2 - w^2)/2
    assert min_time(L, w, a) == pytest.approx(v_peak / a + (v_peak - w) / a, rel=1e-14)


@pytest.mark.parametrize("u_max", [0, 5, 10])
def test_hybrid_captures_within_the_thrust_bound_and_the_physical_minimum_time(u_max):
    sc, r = motor(u_max)
    assert sc.vehicle.accel_max == A_MAX
    assert r.status == "converged", r.message
    assert r.x_distance_from_goal <= 0.5
    assert r.final_speed <= 0.5
    # every applied thrust (NLP intervals and any APF fallback) respects |a| <= accel_max
    a = np.linalg.norm(thrust(r), axis=1)
    assert len(a) == len(r.controls["t"]) - 1 > 0
    assert np.max(a) <= A_MAX + TIGHT, np.max(a)
    # the physical bound, with the run's own final displacement and final speed
    end = final_xy(r)
    if u_max == 0:
        L = float(np.linalg.norm(end - A))
        rest_to_rest = 2.0 * math.sqrt(L_AB)
    else:  # the current is along x only: the y-motion alone
        L = float(end[1] - A[1])
        rest_to_rest = 2.0 * math.sqrt(200.0)
    assert r.t_f >= min_time(L, r.final_speed) - 1e-9
    # the OCP for the same scenario: rest-to-rest, so the plain bound; the hybrid within 15 %
    _, ocp = motor(u_max, "ocp.nodes=60", method="ocp")
    assert ocp.status == "converged", ocp.message
    assert ocp.t_f >= rest_to_rest * (1.0 - 1e-8)
    if u_max == 0:  # no current: the OCP is the bang-bang line, the bound is attained
        assert ocp.t_f == pytest.approx(rest_to_rest, rel=1e-6)
    assert abs(r.t_f - ocp.t_f) <= 0.15 * ocp.t_f, (r.t_f, ocp.t_f)


# ------------------------------------------------------------------ 2. independent re-simulation

def _model_rows(scenario, result):
    return model_controls(scenario, result)


@pytest.mark.parametrize("case", ["motor_u5", "motor_u10", "sail_u0"])
def test_applied_controls_reintegrated_reproduce_the_final_state(case):
    if case == "sail_u0":
        sc, r = run(SAILBOAT_TOML, tuple(sailboat_overrides(0)))
    else:
        sc, r = motor(int(case[7:]))
    U = _model_rows(sc, r)
    t = np.asarray(r.controls["t"], float)
    assert len(t) == len(U) + 1
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(r.trajectory["t"], t, rtol=0, atol=1e-12)
    model = apf_ocp.compile_model(sc)
    x = np.array(list(sc.start) + list(sc.mission.start_velocity), float)
    for k in range(len(U)):
        x = integrate_tight(model, x, U[k], t[k + 1] - t[k])
    np.testing.assert_allclose(x[:2], final_xy(r), rtol=0, atol=1e-6)
    np.testing.assert_allclose(x[2:4], [r.trajectory["vx_water"][-1], r.trajectory["vy_water"][-1]],
                               rtol=0, atol=1e-6)


# ------------------------------------------------------------------ 3. faults: the APF fallback

@pytest.mark.parametrize("apf_dt", [0.1, 0.2])
def test_impossible_time_budget_falls_back_to_the_plain_apf_every_update(apf_dt):
    """Every update misses its budget, so the APF steers throughout: the hybrid's run is
    the APF's, interval for interval (both step the same plant with apf.dt)."""
    extra = ("hybrid.time_budget_s=1e-9", f"apf.dt={apf_dt}")
    sc, h = motor(5, *extra)
    _, a = motor(5, *extra, method="apf")
    c = h.counters
    assert c["updates"] > 0
    assert c["fallback_steps"] == c["updates"]
    assert c["nlp_failures"] + c["over_budget"] == c["updates"]
    # the fallback holds each APF control for apf.dt (the last interval ends on the finish line)
    dts = np.diff(h.controls["t"])
    np.testing.assert_allclose(dts[:-1], sc.apf.dt, rtol=0, atol=1e-9)
    assert 0 < dts[-1] <= sc.apf.dt + 1e-9
    # the same trajectory as the plain APF
    assert len(h.trajectory["t"]) == len(a.trajectory["t"])
    for key in ("x", "y", "vx_water", "vy_water"):
        np.testing.assert_allclose(h.trajectory[key], a.trajectory[key], rtol=0, atol=1e-9)
    np.testing.assert_allclose(thrust(h), thrust(a), rtol=0, atol=1e-9)
    assert h.t_f == pytest.approx(a.t_f, abs=1e-9)
    for key in ("x", "y", "vx", "vy"):
        assert h.final_state[key] == pytest.approx(a.final_state[key], abs=1e-9)
    assert h.status == a.status


def test_a_fallback_steers_for_one_whole_step():
    """Documented (hybrid.py step 3, HybridSettings, docs/scenarios.md): when the NLP fails
    "the APF's control is applied for that step instead", i.e. for hybrid.step = 0.5 s.
    With every update falling back, the updates must then be one per 0.5 s of the run."""
    sc, h = motor(5, "hybrid.time_budget_s=1e-9", "apf.dt=0.1")
    assert sc.hybrid.step == 0.5 and sc.apf.dt == 0.1
    per_update = h.t_f / h.counters["updates"]
    assert h.counters["updates"] == math.ceil(h.t_f / sc.hybrid.step - 1e-9), (
        f"{h.counters['updates']} updates over t_f = {h.t_f:.2f} s: each fallback covers "
        f"{per_update:.3f} s, not hybrid.step = {sc.hybrid.step} s")


def test_one_iteration_nlp_fails_and_the_run_still_ends():
    sc, h = motor(5, "hybrid.max_iter=1")
    c = h.counters
    assert c["updates"] > 0
    assert c["nlp_failures"] > 0
    assert c["fallback_steps"] > 0
    assert h.status in ("converged", "not_converged")
    assert np.all(np.isfinite(final_xy(h)))
    assert np.max(np.linalg.norm(thrust(h), axis=1)) <= A_MAX + TIGHT


# ------------------------------------------------------------------ 4. h -> 0: the saturated APF

def test_one_interval_horizon_is_saturated_steepest_descent():
    """Horizon = one interval dt = 0.1 s, from rest, no current.  The NLP picks a (|a| <= 1)
    to minimise phi_a(r_1) + rho/2 |v_1 - v_des(r_1)|^2 with r_1 = A + a dt^2/2, v_1 = a dt.
    phi_a = 1/2 q |r - B|^2 falls fastest along B - A = -grad phi / q, and its
    unconstrained minimiser a = 2 (B - A)/dt^2 is far outside the disk, so the optimum is
    on the circle |a| = accel_max, along (B - A) (the problem is symmetric about line AB,
    and v_des(r_1) is along B - A with |v_des| >> a dt, pulling the same way): the
    saturated APF's first step."""
    sc, r = motor(0, "hybrid.dt=0.1", "hybrid.step=0.1", "hybrid.horizon=0.1", "apf.saturate=true",
                  "mission.t_max=0.1")
    assert sc.hybrid.nodes == 1 and sc.hybrid.applied == 1
    assert r.counters["updates"] == 1 and r.counters["fallback_steps"] == 0  # the NLP's control
    a0 = thrust(r)[0]
    e = (B - A) / np.linalg.norm(B - A)
    assert np.linalg.norm(a0) == pytest.approx(A_MAX, abs=1e-4)
    angle = math.atan2(e[0] * a0[1] - e[1] * a0[0], float(e @ a0))
    assert abs(angle) <= 1e-3, angle
    # the plain APF's first (saturated) step points the same way
    _, apf = motor(0, "mission.t_max=0.1", method="apf")
    a_apf = thrust(apf)[0]
    assert np.linalg.norm(a_apf) == pytest.approx(A_MAX, rel=1e-12)
    np.testing.assert_allclose(a0, a_apf, rtol=0, atol=1e-4)


# ------------------------------------------------------------------ 5. h -> t_f: the OCP

def test_horizon_beyond_the_minimum_time_plans_to_the_goal_at_rest():
    """h = 40 s > 2 sqrt(|AB|) = 28.6 s: the cost-to-go phi_a + rho/2 |v - v_des|^2 is zero
    only at B at rest (v_des(B) ~ 0), and B is reachable at rest within h, so the optimum
    plan ends there (like the OCP, whose t_f is below h)."""
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, [*CHAPTER_4, "stream.u_max=0", "hybrid.horizon=40", "hybrid.dt=0.5",
                                                "hybrid.step=0.5"])
    assert 40.0 > min_time(L_AB)
    rh = SoundRH(sc)
    x0 = initial_state(sc)
    np.testing.assert_array_equal(x0, [80.0, 0.0, 0.0, 0.0])
    sol = rh.nlp.solve(rh.parameters(x0), rh.first_guess(x0))
    assert sol.success, sol.return_status
    assert sol.states.shape == (81, 4) and sol.controls.shape == (80, 2)
    np.testing.assert_allclose(sol.states[0], x0, atol=1e-9)
    end = sol.states[-1]
    assert np.linalg.norm(end[:2] - B) <= 0.5, end
    assert np.linalg.norm(end[2:4]) <= 0.3, end  # no current: ground speed = water speed
    assert np.max(np.linalg.norm(sol.controls, axis=1)) <= A_MAX + TIGHT
    assert sol.objective == pytest.approx(0.0, abs=1e-3)


# ------------------------------------------------------------------ 6. planner knowledge

def test_planner_without_current_knowledge_does_worse_at_u10():
    _, full = motor(10, "hybrid.current_knowledge='full'")
    _, none = motor(10, "hybrid.current_knowledge='none'")
    assert full.status == "converged", full.message
    assert none.status != "converged" or none.position_error > full.position_error
    assert none.position_error > full.position_error


# ------------------------------------------------------------------ 7. the thesis formulation

def test_thesis_formulation_exceeds_the_physical_thrust_bound():
    """Listing B.8 bounds delta-v per step (0.5 m/s) but leaves the step length tf/N free:
    a short step buys any acceleration."""
    sc, r = motor(0, "hybrid.formulation='thesis'", "hybrid.dt=0.1", "hybrid.horizon=1.5",
                  "hybrid.current_knowledge='none'", "vehicle.accel_max=inf")  # the Listing's idealized boat
    a = np.linalg.norm(thrust(r), axis=1)
    assert np.max(a) > 1.5 * A_MAX, np.max(a)
    # and so it crosses faster than any |a| <= 1 boat could (y-motion, with its final speed)
    L = r.final_state["y"] - A[1]
    assert L > 150.0
    assert r.t_f < min_time(L, r.final_speed), (r.t_f, min_time(L, r.final_speed))


def test_thesis_formulation_rejects_the_sailboat():
    sc = apf_ocp.load_scenario(SAILBOAT_TOML, ["hybrid.formulation='thesis'"])
    with pytest.raises(ScenarioError) as info:
        apf_ocp.solve(sc, "hybrid")
    assert info.value.key == "hybrid.formulation"


# ------------------------------------------------------------------ 8. the sailboat

SAIL_LO, SAIL_HI = 130.0 - 90.0, 130.0 + 90.0  # wind direction 130 deg +- sail_half_range_deg
DRAG_MAX = 2.0


@pytest.mark.parametrize("u_max, extra", [(0, ()), (5, ("mission.finish='goal'",))])
def test_sailboat_hybrid_captures_within_the_sail_bounds(u_max, extra):
    sc, r = run(SAILBOAT_TOML, tuple(sailboat_overrides(u_max)) + extra)
    assert sc.vehicle.drag_max == DRAG_MAX and sc.vehicle.sail_half_range_deg == 90.0
    assert math.degrees(sc.wind.direction) == pytest.approx(130.0)
    assert r.x_distance_from_goal <= 1.0, r.message
    assert r.final_speed <= 0.5, r.message
    theta = np.asarray(r.controls["sail_angle_deg"])
    drag = np.asarray(r.controls["drag_y"])
    assert len(theta) == len(drag) == len(r.controls["t"]) - 1 > 0
    assert np.all(theta >= SAIL_LO - 1e-6) and np.all(theta <= SAIL_HI + 1e-6), (theta.min(), theta.max())
    assert np.all(drag >= -1e-6) and np.all(drag <= DRAG_MAX + 1e-6), (drag.min(), drag.max())


# ------------------------------------------------------------------ 9. bad input

@pytest.mark.parametrize("overrides, key", [
    (["hybrid.horizon=1.0", "hybrid.step=1.5", "hybrid.dt=0.5"], "hybrid.step"),
    (["hybrid.horizon=2.0", "hybrid.step=0.6", "hybrid.dt=0.3"], "hybrid.dt"),  # 2.0 / 0.3 not whole
    (["hybrid.solver='bogus'"], "hybrid.solver"),
    (["hybrid.formulation='x'"], "hybrid.formulation"),
    (["hybrid.time_budget_s=0"], "hybrid.time_budget_s"),
])
def test_bad_hybrid_settings_name_the_key(overrides, key):
    with pytest.raises(ScenarioError) as info:
        apf_ocp.load_scenario(MOTORBOAT_TOML, overrides)
    assert info.value.key == key, str(info.value)
    assert key in str(info.value) and str(MOTORBOAT_TOML) in str(info.value)


def test_cli_bad_horizon_exits_2_without_traceback():
    proc = subprocess.run([sys.executable, "-m", "apf_ocp", "solve", os.path.join("problems", "thesis",
                                                                                "motorboat.toml"),
                           "--method", "hybrid", "--set", "hybrid.horizon=-1"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "error:" in proc.stderr and "hybrid.horizon" in proc.stderr


def test_a_failed_warm_update_is_solved_again_cold():
    """Every warm RH solve is made to fail: each is retried cold (cold_retries), so no update
    falls back to the APF and the run is the cold-started one's."""
    from apf_ocp.guidance.hybrid import run_hybrid
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml", list(CHAPTER_4))
    inner = SoundRH(sc).function

    def warm_fails(x, w, lam_w, lam_g, warm, t):
        out = list(inner(x, w, lam_w, lam_g, warm, t))
        if int(warm):
            out[5] = 0
        return out
    r = run_hybrid(sc, functions={"rh_update": warm_fails})
    c = r.counters
    assert c["cold_retries"] == c["updates"] - 1  # every update but the first starts warm
    assert c["nlp_failures"] == 0 and c["fallback_steps"] == 0
    assert r.status == "converged"
