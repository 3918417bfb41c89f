"""The RH update as one CasADi Function, the stage API of MultipleShooting, and the
hybrid as a law driven by simulate().

References are independent of the update Function: the same NLP solved directly
through ``MultipleShooting.solve`` with hand-shifted guesses, KKT residuals computed
with NumPy from CasADi's derivative Functions, and the law's plan checked against
the controls the Result reports.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.model.discretization import step_function
from apf_ocp.guidance.hybrid import HybridGuidance, SoundRH, ThesisRH
from apf_ocp.sim.simulate import initial_state
from apf_ocp.model.transcription import MultipleShooting

from conftest import MOTORBOAT_TOML, SAILBOAT_TOML


#: the update Function's mechanics on the Chapter 4 law (its w has no carried control): the default
#: law's rate limit and terminal are tested in test_rate_limit.py and test_time_to_go.py
CHAPTER_4 = ("hybrid.terminal='apf'", "hybrid.scheme='full'", "hybrid.rate_limit=0")


def motor(*overrides):
    return apf_ocp.load_scenario(MOTORBOAT_TOML, [*CHAPTER_4, "stream.u_max=5", *overrides])


# ------------------------------------------------------------------ the stage API

def small_nlp(fixed_time=None, path=True):
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("t")
    dyn = ca.Function("f", [x, u, t], [ca.vertcat(x[1], u[0])])
    return MultipleShooting(step_function(dyn, 1), 2, 1, 5, lbu=[-1.0], ubu=[1.0],
                            path=(lambda u: [u[0] ** 2 - 0.5]) if path else None, fixed_time=fixed_time,
                            terminal="free" if fixed_time else "fixed",
                            terminal_cost=(lambda xN, p: ca.sumsqr(xN - p[2:4])) if fixed_time else None)


def test_a_fixed_horizon_has_no_time_variable():
    free, fixed = small_nlp(), small_nlp(fixed_time=2.0)
    assert free.nz == 3 and fixed.nz == 2
    assert free.nw == 6 * 3 + 5 and fixed.nw == 6 * 2 + 5
    # stage-wise layout: z_k then u_k
    assert [fixed.x_slice(k).start for k in range(6)] == [0, 3, 6, 9, 12, 15]
    assert [fixed.u_slice(k).start for k in range(5)] == [2, 5, 8, 11, 14]
    states, controls, t_f = fixed.unpack(fixed.pack(np.arange(12.0).reshape(6, 2), np.arange(5.0)[:, None]))
    np.testing.assert_array_equal(states, np.arange(12.0).reshape(6, 2))
    np.testing.assert_array_equal(controls[:, 0], np.arange(5.0))
    assert t_f == 2.0


def test_per_stage_control_bounds_can_be_read_and_set():
    nlp = small_nlp(fixed_time=2.0)
    lo, hi = nlp.control_bounds(3)
    np.testing.assert_array_equal(lo, [-1.0])
    np.testing.assert_array_equal(hi, [1.0])
    nlp.set_control_bounds(3, [-0.2], [0.3])
    assert nlp.lbw[nlp.u_slice(3)][0] == -0.2 and nlp.ubw[nlp.u_slice(3)][0] == 0.3
    assert nlp.control_bounds(2)[0][0] == -1.0  # the other stages keep theirs


@pytest.mark.parametrize("n", [1, 2, 4])
def test_shift_moves_whole_stages_and_acts_alike_on_numbers_and_symbols(n):
    nlp = small_nlp(fixed_time=2.0)
    N = nlp.N
    states = np.arange(2.0 * (N + 1)).reshape(N + 1, 2)
    controls = 100.0 + np.arange(N, dtype=float)[:, None]
    w = nlp.pack(states, controls)
    lam_w = np.arange(nlp.nw, dtype=float)
    lam_g = np.arange(nlp.ng, dtype=float)
    ws, lws, lgs = nlp.shift(w, lam_w, lam_g, n)
    s2, c2, _ = nlp.unpack(ws)
    want_states = np.vstack([states[n:], np.repeat(states[-1:], n, axis=0)])
    want_controls = np.vstack([controls[n:], np.repeat(controls[-1:], n, axis=0)])
    np.testing.assert_array_equal(s2, want_states)
    np.testing.assert_array_equal(c2, want_controls)
    # multipliers: stage k takes stage min(k + n, N - 1)'s (state, control, constraints)
    stage_w = nlp.nz + nlp.nu
    for k in range(N):
        src = min(k + n, N - 1)
        np.testing.assert_array_equal(lws[k * stage_w:(k + 1) * stage_w], lam_w[src * stage_w:(src + 1) * stage_w])
    np.testing.assert_array_equal(lws[N * stage_w:], lam_w[N * stage_w:])
    stage_g = nlp.nz + 1  # gap rows and one path row
    np.testing.assert_array_equal(lgs[:2], lam_g[:2])  # the initial-state rows keep theirs
    for k in range(N):
        src = min(k + n, N - 1)
        np.testing.assert_array_equal(lgs[2 + k * stage_g:2 + (k + 1) * stage_g],
                                      lam_g[2 + src * stage_g:2 + (src + 1) * stage_g])
    # the same map on CasADi symbols
    W, LW, LG = ca.MX.sym("w", nlp.nw), ca.MX.sym("lw", nlp.nw), ca.MX.sym("lg", nlp.ng)
    f = ca.Function("shift", [W, LW, LG], list(nlp.shift(W, LW, LG, n)))
    for got, want in zip(f(w, lam_w, lam_g), (ws, lws, lgs)):
        np.testing.assert_array_equal(np.asarray(got).ravel(), want)


@pytest.mark.parametrize("n", [1, 3])
def test_a_shift_with_a_start_time_resimulates_the_tail_without_defects(n):
    """shift(..., t0): the first N - n stages are the plan's, the last n states follow
    from the stage Function with the repeated last control, so every gap row is zero."""
    nlp = small_nlp(fixed_time=2.0)
    p = np.array([0.0, 0.0, 1.0, 0.0, 0.0])
    sol = nlp.solve(p, nlp.pack(np.zeros((6, 2)), np.zeros((5, 1))))
    plain, _, _ = nlp.shift(sol.w, sol.lam_w, sol.lam_g, n)
    rolled, _, _ = nlp.shift(sol.w, sol.lam_w, sol.lam_g, n, t0=0.0)
    s_plain, c_plain, _ = nlp.unpack(plain)
    s_rolled, c_rolled, _ = nlp.unpack(rolled)
    N = nlp.N
    np.testing.assert_array_equal(s_rolled[:N - n + 1], s_plain[:N - n + 1])
    np.testing.assert_array_equal(c_rolled, c_plain)
    for k in range(N):
        nxt = np.asarray(nlp.stage_fn(s_rolled[k], c_rolled[k], 0.0)).ravel()
        if k >= N - n:
            np.testing.assert_allclose(s_rolled[k + 1], nxt, atol=1e-12)
    gap_plain = np.linalg.norm(s_plain[N] - np.asarray(nlp.stage_fn(s_plain[N - 1], c_plain[N - 1], 0.0)).ravel())
    assert gap_plain > 1e-3  # repeating the last state leaves a gap; the roll-out closes it
    W = ca.MX.sym("w", nlp.nw)
    f = ca.Function("rolled", [W], [nlp.shift(W, W, ca.MX.sym("g", nlp.ng), n, t0=0.0)[0]])
    np.testing.assert_allclose(np.asarray(f(sol.w)).ravel(), rolled, atol=1e-12)


def test_kkt_function_vanishes_at_a_solution_and_not_elsewhere():
    nlp = small_nlp(fixed_time=2.0)
    p = np.array([0.0, 0.0, 1.0, 0.0, 0.0])  # [x_start, x_goal, t0]
    sol = nlp.solve(p, nlp.pack(np.zeros((6, 2)), np.zeros((5, 1))))
    assert sol.success
    kkt = nlp.kkt_function()
    viol, dual = (float(v) for v in kkt(sol.w, p, sol.lam_w, sol.lam_g))
    assert viol <= 1e-8 and dual <= 1e-6
    # an independent gradient of the Lagrangian, from CasADi's derivative Functions, in NumPy
    grad_f = ca.Function("gf", [nlp.nlp["x"], nlp.nlp["p"]], [ca.gradient(nlp.nlp["f"], nlp.nlp["x"])])
    jac_g = ca.Function("jg", [nlp.nlp["x"], nlp.nlp["p"]], [ca.jacobian(nlp.nlp["g"], nlp.nlp["x"])])
    moved = sol.w + 0.05
    grad_L = (np.asarray(grad_f(moved, p)).ravel() + np.asarray(jac_g(moved, p)).T @ sol.lam_g + sol.lam_w)
    _, dual_moved = (float(v) for v in kkt(moved, p, sol.lam_w, sol.lam_g))
    assert dual_moved == pytest.approx(np.max(np.abs(grad_L)), rel=1e-12)
    assert dual_moved > 1e-3


# ------------------------------------------------------------------ the update Function

def test_first_update_is_the_cold_solve_of_the_same_nlp():
    sc = motor()
    rh = SoundRH(sc)
    x0 = initial_state(sc)
    guess = rh.first_guess(x0)
    u, dt, w, lam_w, lam_g, ok, viol, dual = rh.function(x0, guess, np.zeros(rh.nlp.nw), np.zeros(rh.nlp.ng), 0, 0.0)
    direct = rh.nlp.solve(rh.parameters(x0), guess)
    assert direct.success and int(ok) == 1
    np.testing.assert_allclose(np.asarray(w).ravel(), direct.w, rtol=0, atol=1e-9)
    n = sc.hybrid.applied
    np.testing.assert_allclose(np.asarray(u).T, direct.controls[:n], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(dt).ravel(), [sc.hybrid.dt] * n)
    assert rh.solver_stats(0)["iter_count"] == direct.iterations


def test_warm_update_shifts_inside_the_function():
    """warm = 1 equals solving the warm instance from the hand-shifted previous plan."""
    sc = motor()
    rh = SoundRH(sc)
    x0 = initial_state(sc)
    first = rh.nlp.solve(rh.parameters(x0), rh.first_guess(x0))
    x1 = first.states[sc.hybrid.applied] + np.array([0.01, -0.02, 0.001, 0.0])  # the measured state differs
    out = rh.function(x1, first.w, first.lam_w, first.lam_g, 1, 0.0)
    ws, lws, lgs = rh.nlp.shift(first.w, first.lam_w, first.lam_g, sc.hybrid.applied, t0=0.0)
    ref = rh.nlp.solve(rh.parameters(x1), rh.nlp.with_initial_state(ws, x1), lws, lgs, warm=True)
    assert ref.success and int(out[5]) == 1
    np.testing.assert_allclose(np.asarray(out[2]).ravel(), ref.w, rtol=0, atol=1e-9)
    assert rh.solver_stats(1)["iter_count"] == ref.iterations
    np.testing.assert_allclose(np.asarray(out[2]).ravel()[rh.nlp.x_slice(0)], x1, atol=1e-9)


def test_update_flags_a_failed_solve():
    sc = motor("hybrid.max_iter=1")
    rh = SoundRH(sc)
    x0 = initial_state(sc)
    out = rh.function(x0, rh.first_guess(x0), np.zeros(rh.nlp.nw), np.zeros(rh.nlp.ng), 0, 0.0)
    assert int(out[5]) == 0
    assert not rh.solver_stats(0)["success"]
    assert float(out[6]) > 1e-5 or float(out[7]) > 1e-3


def test_sailboat_update_returns_sail_angles_within_bounds():
    sc = apf_ocp.load_scenario(SAILBOAT_TOML)
    rh = SoundRH(sc)
    x0 = initial_state(sc)
    out = rh.function(x0, rh.first_guess(x0), np.zeros(rh.nlp.nw), np.zeros(rh.nlp.ng), 0, 0.0)
    assert int(out[5]) == 1
    u = np.asarray(out[0]).T
    lo, hi = sc.vehicle.control_bounds(sc.wind)
    assert u.shape == (sc.hybrid.applied, 2)
    assert np.all(u >= np.array(lo) - 1e-9) and np.all(u <= np.array(hi) + 1e-9)
    # mapped back from the relaxed pushes: the vehicle's dynamics reproduce them
    w = np.asarray(out[2]).ravel()
    pushes = np.array([w[rh.nlp.u_slice(k)] for k in range(sc.hybrid.applied)])
    np.testing.assert_allclose(rh.relaxation.from_controls(u), pushes, atol=1e-9)


def test_thesis_update_rolls_out_its_own_guess():
    sc = motor("hybrid.formulation='thesis'", "hybrid.dt=0.1", "hybrid.horizon=1.5", "hybrid.current_knowledge='none'")
    rh = ThesisRH(sc)
    x0 = initial_state(sc)
    out = rh.function(x0, np.zeros(rh.nlp.nw), np.zeros(rh.nlp.nw), np.zeros(rh.nlp.ng), 0, 0.0)
    assert int(out[5]) == 1
    w = np.asarray(out[2]).ravel()
    states, controls, t_f = rh.nlp.unpack(w)
    np.testing.assert_allclose(states[-1], rh.parameters(x0)[4:8], atol=1e-6)  # ends at the APF's state
    dt = np.asarray(out[1]).ravel()
    np.testing.assert_allclose(dt, t_f / rh.N)
    np.testing.assert_allclose(np.asarray(out[0]).T, controls[:sc.hybrid.applied] / dt[:, None], rtol=1e-12)


# ------------------------------------------------------------------ the hybrid as a law

def test_the_law_plays_back_each_plan_then_replans():
    sc = motor()
    law = HybridGuidance(sc)
    x = initial_state(sc)
    u0 = law(0.0, x)
    assert law.counters["updates"] == 1 and law.hold == sc.hybrid.dt
    for _ in range(sc.hybrid.applied - 1):  # the rest of the plan: no new update
        law(0.0, x)
    assert law.counters["updates"] == 1
    law(0.0, x)
    assert law.counters["updates"] == 2
    assert np.linalg.norm(u0) <= sc.vehicle.accel_max + 1e-6


def test_result_controls_are_the_plans_in_order():
    """Every replanning of a run applies hybrid.applied intervals of hybrid.dt: the Result's
    control grid is that, up to the last interval cut at the finish line."""
    sc = motor()
    r = apf_ocp.solve(sc, "hybrid")
    dts = np.diff(r.controls["t"])
    assert r.counters["fallback_steps"] == 0
    np.testing.assert_allclose(dts[:-1], sc.hybrid.dt, rtol=0, atol=1e-9)
    assert r.counters["updates"] == int(np.ceil(len(dts) / sc.hybrid.applied))


@pytest.mark.parametrize("u_max", [0, 5])
def test_sqpmethod_converges_on_the_motorboat(u_max):
    """With T no longer a variable of the fixed-horizon NLP, sqpmethod/qrqp solves it."""
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, [f"stream.u_max={u_max}", "hybrid.solver='sqpmethod'"])
    r = apf_ocp.solve(sc, "hybrid")
    assert r.status == "converged", r.message
    c = r.counters
    assert c["nlp_failures"] <= 0.1 * c["updates"], c
    assert np.max(np.hypot(r.controls["accel_x"], r.controls["accel_y"])) <= sc.vehicle.accel_max + 1e-6


def test_a_users_own_law_runs_through_the_one_loop():
    """A plain Law subclass: thrust (0, 0.5) - 0.5 v, held 0.2 s, no current.  Re-simulated
    here exactly (constant thrust over each hold: v' = a, y' = v), with the finish-line
    crossing solved from the last interval's quadratic."""
    from apf_ocp.model.model import compile_model
    from apf_ocp.sim.simulate import Law, run_law

    class Damped(Law):
        hold = 0.2

        def __call__(self, t, x):
            return np.array([0.0, 0.5]) - 0.5 * x[2:4]

    line = 150.05  # off the 0.2 m grid the boat's y settles onto, so the crossing is strict
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=0", f"mission.goal=[80.0, {line}]"])
    r = run_law("damped", compile_model(sc), Damped(), 0.0)
    y, v, t, h = 0.0, 0.0, 0.0, 0.2
    while True:
        a = 0.5 - 0.5 * v
        y_next = y + h * v + 0.5 * a * h * h
        if y_next > line:
            s = 2 * (line - y) / (v + np.sqrt(v * v + 2 * a * (line - y)))  # y + v s + a s^2 / 2 = line
            t += s
            break
        y, v, t = y_next, v + a * h, t + h
    assert r.t_f == pytest.approx(t, abs=1e-8)
    assert r.final_state["y"] == pytest.approx(line, abs=1e-9)
    assert r.final_state["x"] == pytest.approx(80.0, abs=1e-12)
    # the largest command is the first, |a| = 0.5 against the file's accel_max = 1: never limited
    assert r.counters["limited_steps"] == 0
    assert r.counters["max_command_ratio"] == pytest.approx(0.5 / sc.vehicle.accel_max, rel=1e-12)
    assert r.compute.steps == len(r.controls["t"]) - 1


# ------------------------------------------------------------------ the real-time iteration (hybrid.scheme = "rti")

TABLE_3_1 = (SAILBOAT_TOML, MOTORBOAT_TOML)


def time_to_go(path, *overrides):
    return apf_ocp.load_scenario(path, [*CHAPTER_4, "hybrid.terminal='time_to_go'", "stream.u_max=5", *overrides])


def test_the_rti_qp_has_hpipms_stage_structure_and_its_step_matches_a_full_warm_solve():
    """The QP rows in HPIPM's order (each stage's gap rows, then its own constraints), and one step
    from the shifted optimum at a slightly moved state lands near the full warm solve's optimum
    (a Newton-type step from a nearby point, damped by the Hessian's margin: the distance to the
    optimum shrinks more than tenfold)."""
    sc = time_to_go(TABLE_3_1[1], "hybrid.scheme='rti'")
    rh = SoundRH(sc)
    order, nx, nu, ng = rh.rti.structure
    N = rh.nlp.N
    assert sorted(order) == list(range(rh.nlp.ng))
    assert nx == [4] * (N + 1) and nu == [2] * N + [0] and sum(nx[1:]) + sum(ng) == rh.nlp.ng
    assert ng[0] >= 4  # the initial-state rows are stage 0's constraints
    x0 = initial_state(sc)
    first = rh.nlp.solve(rh.parameters(x0), rh.first_guess(x0))
    n = sc.hybrid.applied
    ws, lws, lgs = rh.nlp.shift(first.w, first.lam_w, first.lam_g, n, t0=0.5)
    x1 = first.states[n] + np.array([0.01, -0.02, 0.001, 0.0])
    w, lam_w, lam_g = (np.asarray(v).ravel() for v in rh.rti.iterate(x1, ws, lws, lgs, 0.5))
    ref = rh.nlp.solve(rh.parameters(x1, 0.5), rh.nlp.with_initial_state(ws, x1), lws, lgs, warm=True)
    assert ref.success
    np.testing.assert_allclose(w[rh.nlp.x_slice(0)], x1, atol=1e-9)  # the measurement is embedded
    assert np.max(np.abs(w - ref.w)) < 0.1 * np.max(np.abs(ws - ref.w))
    # the preparation does not see the measurement
    assert not any(rh.rti.prepare.name_in(i) == "x" for i in range(rh.rti.prepare.n_in()))


def test_a_rejected_rti_step_falls_back_to_the_full_solve(monkeypatch):
    """With bounds no step meets (and no held plan allowed), the update Function returns the full
    warm solve's point."""
    from apf_ocp.guidance import rti
    monkeypatch.setattr(rti, "RTI_PRIMAL_TOL", -1.0)
    monkeypatch.setattr(rti, "RTI_APPLY_TOL", -1.0)
    sc = time_to_go(TABLE_3_1[1], "hybrid.scheme='rti'")
    rh = SoundRH(sc)
    x0 = initial_state(sc)
    first = rh.nlp.solve(rh.parameters(x0), rh.first_guess(x0))
    n = sc.hybrid.applied
    x1 = first.states[n] + np.array([0.01, -0.02, 0.001, 0.0])
    out = rh.function(x1, first.w, first.lam_w, first.lam_g, 1, 0.5)
    ws, lws, lgs = rh.nlp.shift(first.w, first.lam_w, first.lam_g, n, t0=0.5)
    ref = rh.nlp.solve(rh.parameters(x1, 0.5), rh.nlp.with_initial_state(ws, x1), lws, lgs, warm=True)
    step = np.asarray(rh.rti.iterate(x1, ws, lws, lgs, 0.5)[0]).ravel()
    assert int(out[5]) == 1 and ref.success
    np.testing.assert_allclose(np.asarray(out[2]).ravel(), ref.w, rtol=0, atol=1e-9)
    assert np.max(np.abs(step - ref.w)) > 1e-6  # and that is not the RTI step's point
    assert float(out[6]) <= 1e-5 and float(out[7]) <= 1e-3  # the strict check of the full solve


@pytest.mark.parametrize("path", TABLE_3_1)
def test_rti_reaches_the_goal_as_the_full_scheme_does(path):
    """Table 3.1 sailboat and the thesis motorboat (U_max = 5, time-to-go terminal): the RTI run
    has the full scheme's status and a final time at most one and a half hybrid steps later (the
    sailboat's RTI plans brake a step early: 0.5-0.6 s later, the motorboat's agree to 0.01 s)."""
    full = apf_ocp.solve(time_to_go(path), "hybrid")
    sc = time_to_go(path, "hybrid.scheme='rti'")
    fast = apf_ocp.solve(sc, "hybrid")
    assert fast.status == full.status == "converged", fast.message
    assert fast.t_f - full.t_f <= 1.5 * sc.hybrid.step  # not slower (faster is allowed: its SQP steps may do better)
    assert fast.counters["fallback_steps"] == 0
    assert fast.position_error <= sc.mission.goal_tol and fast.final_speed <= sc.mission.speed_tol


@pytest.mark.parametrize("override, words", [("hybrid.scheme='newton'", "choose one of full, rti"),
                                              ("hybrid.scheme=1", "expected one of")])
def test_bad_scheme_input_names_the_key(override, words):
    with pytest.raises(apf_ocp.ScenarioError) as err:
        apf_ocp.load_scenario(MOTORBOAT_TOML, [override])
    assert "hybrid.scheme" in str(err.value) and words in str(err.value)


def test_the_thesis_formulation_runs_its_cold_solves_under_the_default_scheme():
    """Listing B.8 cold-starts IPOPT every update: with the default scheme (rti) it has no RTI."""
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["hybrid.formulation='thesis'", "hybrid.current_knowledge='none'",
                                                "vehicle.accel_max=inf"])
    assert sc.hybrid.scheme == "rti"
    law = HybridGuidance(sc)
    assert isinstance(law.rh, ThesisRH) and law.rh.rti is None and "rti_steps" not in law.counters


def test_the_capture_ocp_takes_rti_steps_from_its_last_plan_re_timed():
    """The capture OCP (free final time T, carried per stage as T_{k+1} = T_k) keeps HPIPM's stage
    structure with nz = nx + 1; its last plan re-timed to the next update starts at the plan's own
    node n with T (N - n)/N left; and one RTI step from there at a slightly moved state embeds the
    measurement, cuts the Lagrangian's gradient at least fourfold and lands within 2 % of the full
    capture solve's final time (three end games, 3-10 m from the goal at 1.5-2.5 m/s)."""
    sc = time_to_go(TABLE_3_1[1], "hybrid.scheme='rti'")
    rh = SoundRH(sc)
    capture, N = rh.capture, rh.capture.nlp.N
    order, nz, nu, ng = capture.rti.structure
    assert nz == [5] * (N + 1) and nu == [2] * N + [0] and sum(nz[1:]) + sum(ng) == capture.nlp.ng
    goal = np.array(sc.goal)
    for offset in ([-3.0, -6.0, 0.0, 1.5], [-1.0, -8.0, 0.0, 2.0], [2.0, -10.0, 0.5, 2.5]):
        x0 = np.r_[goal, 0.0, 0.0] + offset
        p0 = capture.aim(sc, rh.parameters(x0, 0.0))
        states = x0 + np.linspace(0.0, 1.0, N + 1)[:, None] * (p0[4:8] - x0)
        controls, _ = capture.solve(p0, capture.nlp.pack(states, np.zeros((N, 2)), 6.0))
        assert controls is not None
        old_states, _, T = capture.nlp.unpack(capture.last)
        n = capture.applied
        w_bar, lam_w_bar, lam_g_bar = capture.retimed()
        new_states, _, T_bar = capture.nlp.unpack(w_bar)
        np.testing.assert_allclose(new_states[0], old_states[n], atol=1e-12)
        np.testing.assert_allclose(new_states[-1], old_states[-1], atol=1e-12)
        assert T_bar == pytest.approx(T * (N - n) / N)
        t1 = sum(dt for _, dt in controls)
        x1 = old_states[n] + np.array([0.01, -0.02, 0.001, 0.0])
        p1 = capture.aim(sc, rh.parameters(x1, t1))
        ref = capture.nlp.solve(p1, capture.nlp.with_initial_state(w_bar, x1), seeded=True)
        assert ref.success
        w, lam_w, lam_g = (np.asarray(v).ravel() for v in capture.rti.feedback(
            x1, w_bar, lam_w_bar, lam_g_bar, *capture.rti.prepare(w_bar, lam_g_bar, t1)))
        np.testing.assert_allclose(w[capture.nlp.x_slice(0)], x1, atol=1e-9)
        dual_before = float(capture.kkt(capture.nlp.with_initial_state(w_bar, x1), p1, lam_w_bar, lam_g_bar)[1])
        assert float(capture.kkt(w, p1, lam_w, lam_g)[1]) < 0.25 * dual_before
        assert capture.nlp.unpack(w)[2] == pytest.approx(ref.t_f, rel=2e-2)


def test_the_prepared_rti_update_is_the_one_call_update():
    """The law's two calls, ``rti_prepare`` right after a plan and ``rti_feedback`` at the next
    measurement, return what the one-call update Function does (its ninth output the RTI flag),
    and the feedback also the time left after the new plan's horizon."""
    sc = time_to_go(TABLE_3_1[1], "hybrid.scheme='rti'")
    rh = SoundRH(sc)
    x0 = initial_state(sc)
    first = rh.nlp.solve(rh.parameters(x0), rh.first_guess(x0))
    x1 = first.states[sc.hybrid.applied] + np.array([0.01, -0.02, 0.001, 0.0])
    whole = rh.function(x1, first.w, first.lam_w, first.lam_g, 1, 0.5)
    split = rh.rti_feedback(x1, 0.5, *rh.rti_prepare(first.w, first.lam_w, first.lam_g, 0.5))
    assert len(whole) == 9 and len(split) == 10 and int(whole[8]) == 1
    for a, b in zip(whole, split):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-10)
    x_N = np.asarray(whole[2]).ravel()[rh.nlp.x_slice(rh.nlp.N)]  # and the time left after the plan
    assert float(split[9]) == pytest.approx(float(rh.time_left(x_N, rh.parameters(x1, 0.5))), abs=1e-12)
    assert len(SoundRH(time_to_go(TABLE_3_1[1])).function(x1, first.w, first.lam_w, first.lam_g, 1, 0.5)) == 8


def test_a_run_counts_its_rti_steps_and_full_solves():
    """Every warm fixed-horizon update is an accepted RTI step or a full solve, and every capture
    update after the first; the feedback phase is a part of each update; the full scheme has no
    RTI counters."""
    sc = time_to_go(TABLE_3_1[1], "hybrid.scheme='rti'")
    r = apf_ocp.solve(sc, "hybrid")
    c = r.counters
    assert r.status == "converged" and c["fallback_steps"] == c["capture_failures"] == 0
    assert c["rti_steps"] + c["rti_fallbacks"] == c["updates"] - c["capture_updates"] - 1
    assert c["capture_updates"] >= 2 and c["capture_rti_steps"] + c["capture_rti_fallbacks"] == c["capture_updates"] - 1
    assert c["capture_rti_steps"] >= 1
    assert c["rti_steps"] > c["rti_fallbacks"]
    assert 0 < r.extra["feedback_median_s"] <= r.compute.per_step_median_s
    assert "rti_steps" not in apf_ocp.solve(time_to_go(TABLE_3_1[1]), "hybrid").counters
