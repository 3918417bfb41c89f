"""The control's rate limit (``MultipleShooting(rate_limit=...)``, ``hybrid.rate_limit``).

References: the jerk-limited rest-to-rest minimum time on a line (a trapezoidal acceleration
profile, in closed form), the bang-bang time without the limit, and the hybrid's applied controls
read back from its Result, checked against the bound it was given.
"""
from __future__ import annotations

import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.errors import ScenarioError
from apf_ocp.guidance.hybrid import HybridGuidance
from apf_ocp.guidance.rti import RTI_PRIMAL_TOL
from apf_ocp.model.discretization import step_function
from apf_ocp.model.transcription import MultipleShooting

from conftest import MOTORBOAT_TOML

ACCEL, DISTANCE = 1.0, 10.0


def line_ocp(rate_limit, nodes=40):
    """Rest to rest over DISTANCE on a line, |a| <= ACCEL, free final time."""
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("t")
    dyn = ca.Function("f", [x, u, t], [ca.vertcat(x[1], u[0])])
    return MultipleShooting(step_function(dyn, 1), 2, 1, nodes, lbu=[-ACCEL], ubu=[ACCEL], t_max=50.0,
                            rate_limit=rate_limit, tol=1e-9)


def solve_line(nlp, previous=0.0):
    p = nlp.parameter_vector(np.zeros(2), [DISTANCE, 0.0], 0.0, [previous] if nlp.n_prev else None)
    T0 = 8.0
    tn = np.linspace(0, 1, nlp.N + 1)
    states = np.c_[DISTANCE * (3 * tn ** 2 - 2 * tn ** 3), DISTANCE * 6 * (tn - tn ** 2) / T0]
    controls = np.where(tn[:-1] < 0.5, 0.5, -0.5)[:, None]
    sol = nlp.solve(p, nlp.pack(states, controls, T0, [previous] if nlp.n_prev else None))
    assert sol.success, sol.return_status
    return sol


def jerk_limited_time(jerk):
    """The continuous rest-to-rest minimum time with |a| <= ACCEL and |a'| <= jerk, from a = 0 (the
    end may brake at full -ACCEL): ramp up for tau = A / J, hold A for t1, ramp to -A over 2 tau, hold
    -A for t1 + tau / 2 until at rest; t1 the root of the distance condition (bisection)."""
    tau = ACCEL / jerk

    def distance(t1):
        v1, x1 = ACCEL * tau / 2, ACCEL * tau ** 2 / 6
        v2 = v1 + ACCEL * t1
        x2 = x1 + v1 * t1 + ACCEL * t1 ** 2 / 2
        return x2 + 2 * tau * v2 + 2 / 3 * ACCEL * tau ** 2 + v2 ** 2 / (2 * ACCEL)

    lo, hi = 0.0, DISTANCE
    assert distance(lo) < DISTANCE < distance(hi)  # the hold at ACCEL exists
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if distance(mid) < DISTANCE else (lo, mid)
    return 3.5 * tau + 2 * lo  # tau + t1 + 2 tau + (t1 + tau / 2)


def test_without_the_limit_the_line_is_bang_bang():
    sol = solve_line(line_ocp(None))
    assert sol.t_f == pytest.approx(2 * math.sqrt(DISTANCE / ACCEL), rel=1e-6)
    assert np.max(np.abs(np.diff(sol.controls[:, 0]))) > 1.9 * ACCEL  # the switch is one jump


@pytest.mark.parametrize("jerk", [0.5, 2.0])
def test_the_limited_line_converges_to_the_jerk_limited_time_and_keeps_the_bound(jerk):
    errors = []
    for nodes in (80, 160):
        nlp = line_ocp(jerk, nodes=nodes)
        assert nlp.n_prev == 1 and nlp.nz == 2 + 1 + 1  # z_k = [x_k; u_{k-1}; T_k]
        sol = solve_line(nlp)
        dt = sol.t_f / nlp.N
        steps = np.abs(np.diff(np.r_[0.0, sol.controls[:, 0]]))  # from u_{-1} = 0
        assert steps.max() <= jerk * dt * (1 + 1e-6)
        # held controls step up at the start of each interval, the ramp at its end: dt/2 ahead of it
        errors.append(sol.t_f - jerk_limited_time(jerk))
        assert -dt <= errors[-1] < 0
        carried = np.array([sol.w[nlp.previous_slice(k)][0] for k in range(1, nlp.N + 1)])
        np.testing.assert_allclose(carried, sol.controls[:, 0], atol=1e-9)  # z_k carries u_{k-1}
    assert 0.4 < errors[1] / errors[0] < 0.6  # first order in dt
    assert sol.t_f > 2 * math.sqrt(DISTANCE / ACCEL) * 1.02  # slower than bang-bang


def test_the_previous_control_is_a_parameter():
    nlp = line_ocp(0.5, nodes=80)
    p = nlp.parameter_vector(np.array([1.0, 2.0]), [3.0, 4.0], 7.0, [0.25])
    np.testing.assert_array_equal(p, [1, 2, 3, 4, 0.25, 7])
    assert nlp.np == 6 and len(nlp.initial_rows) == 3
    sol = solve_line(nlp, previous=ACCEL)  # already at full thrust: no ramp up to pay for
    assert abs(sol.controls[0, 0] - ACCEL) <= 0.5 * sol.t_f / nlp.N * (1 + 1e-6)
    assert sol.t_f < solve_line(nlp).t_f


def thesis_motorboat(rate):
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=5"])
    return sc.replace(hybrid=replace(sc.hybrid, terminal="time_to_go", scheme="rti", rate_limit=rate))


def applied_changes(result):
    u = np.array([result.controls["accel_x"], result.controls["accel_y"]]).T
    return np.linalg.norm(np.diff(np.vstack([np.zeros(2), u]), axis=0), axis=1)


def test_the_hybrid_keeps_its_rate_bound_and_without_it_flips():
    free = apf_ocp.solve(thesis_motorboat(0.0), "hybrid")
    limited = apf_ocp.solve(thesis_motorboat(2.0), "hybrid")
    for r in (free, limited):
        assert r.converged
        assert r.counters["fallback_steps"] == 0  # every control is a plan's: the bound covers all of them
    dt = limited.settings["hybrid"]["dt"]
    bound = 2.0 * 1.0 * dt  # rate_limit * accel_max * dt
    # an accepted RTI step may leave RTI_PRIMAL_TOL on the scaled row |du|^2 / bound^2 - 1
    assert applied_changes(limited).max() <= bound * math.sqrt(1 + RTI_PRIMAL_TOL)
    assert applied_changes(free).max() > 1.5 * bound
    assert limited.t_f <= free.t_f * 1.03


def test_a_rate_limit_is_checked():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML)
    with pytest.raises(ScenarioError, match="hybrid.rate_limit"):
        replace(sc.hybrid, rate_limit=-1.0)
    with pytest.raises(ScenarioError, match="hybrid.rate_limit"):
        replace(sc.hybrid, rate_limit="fast")
    with pytest.raises(ScenarioError, match="at least 0.1"):
        replace(sc.hybrid, rate_limit=1e-9)
    law = HybridGuidance(thesis_motorboat(3.0))
    assert law.rh.slew == pytest.approx(3.0) and law.rh.nlp.n_prev == 2
    assert HybridGuidance(thesis_motorboat(0.0)).rh.nlp.n_prev == 0


def test_after_an_unsaturated_apf_step_the_next_plan_starts_from_a_feasible_control():
    """The APF without saturation commands any thrust; the control the next plan ramps from is that
    command brought into the thrust disk, so one forced fallback costs one fallback, not the run."""
    from apf_ocp.guidance.hybrid import run_hybrid
    from apf_ocp.guidance.rh_update import planned_control
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=5", "apf.saturate=false"])
    inner = HybridGuidance(sc).rh.function
    calls = []

    def first_fails(*args):
        out = list(inner(*args))
        calls.append(1)
        if len(calls) == 1:  # the first update (cold: no retry)
            out[5] = 0
        return out
    r = run_hybrid(sc, functions={"rh_update": first_fails})
    assert r.counters["fallback_steps"] == 1 and r.counters["nlp_failures"] == 1
    assert r.converged, r.message
    law = HybridGuidance(sc)
    v = planned_control(sc, None, law.rh.nlp, np.array([80.0, 400.0]))
    assert np.hypot(*v) == pytest.approx(1.0) and v[1] / v[0] == pytest.approx(5.0)
