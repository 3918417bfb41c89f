"""The real-time iteration's condensed QP (guidance/condensing.py), its further SQP steps and held
plans (guidance/rti.py), and the capture's re-timing and guess written once for numbers and CasADi
symbols (guidance/capture.py: retimed_plan, capture_guess)."""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.guidance import rti as rti_module
from apf_ocp.guidance.capture import capture_guess, final_time_index, retimed_plan
from apf_ocp.guidance.condensing import CondensedQP
from apf_ocp.guidance.hybrid import SoundRH
from apf_ocp.sim.simulate import initial_state

ROOT = Path(__file__).resolve().parents[1]
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"
DEFAULT = ["stream.u_max=5", "hybrid.terminal='time_to_go'", "hybrid.scheme='rti'"]

pytestmark = pytest.mark.skipif(not ca.has_conic("daqp"), reason="no DAQP in this CasADi")


@pytest.fixture(scope="module")
def rh():
    return SoundRH(apf_ocp.load_scenario(SAILBOAT, DEFAULT))


@pytest.fixture(scope="module")
def first(rh):
    """A converged plan from the start, and the plan shifted to the next update."""
    sc = rh.scenario
    x0 = initial_state(sc)
    sol = rh.nlp.solve(rh.parameters(x0), rh.first_guess(x0))
    assert sol.success
    return sol


def qp_kkt(rti, w_bar, lam_g_bar, t, x, d, lam_w, lam_g):
    """The full (uncondensed) QP's KKT residuals at (d, lam_w, lam_g), formed from the NLP directly:
    |H d + grad f + J'lam_g + lam_w|_inf, and the rows' and bounds' largest violation."""
    nlp = rti.nlp
    w, p, g, f = nlp.nlp["x"], nlp.nlp["p"], nlp.nlp["g"], nlp.nlp["f"]
    lam = type(w).sym("lam", nlp.ng)
    curved = sorted(set(range(nlp.ng)) - {r for k in range(nlp.N) for r in rti.stage_rows[k][:nlp.nz]})
    H = rti_module.convex_blocks(ca.hessian(f + ca.dot(lam[curved], g[curved]), w)[0], nlp)
    lin = ca.Function("lin", [w, p, lam], [g, ca.jacobian(g, w), ca.gradient(f, w), H])
    p_bar = nlp.parameter_vector(w_bar[nlp.x_slice(0)], rti.goal, t, w=w_bar)  # linearised at the plan's own x_0
    gv, J, gf, Hv = (np.asarray(ca.DM(v)) for v in lin(w_bar, p_bar, lam_g_bar))
    gv, gf = gv.ravel(), gf.ravel()
    stationarity = np.abs(Hv @ d + gf + J.T @ lam_g + lam_w).max()
    rows, bounds = gv + J @ d, w_bar + d
    moved = np.zeros(nlp.ng)  # the measured state moves the initial rows' bounds
    moved[rti.initial_rows] = x - w_bar[nlp.x_slice(0)]
    primal = max(np.max(nlp.lbg + moved - rows), np.max(rows - nlp.ubg - moved), np.max(nlp.lbw - bounds),
                 np.max(bounds - nlp.ubw))
    return stationarity, primal


def test_the_condensed_step_solves_the_full_qp(rh, first):
    """The step and the multipliers the condensed QP returns (the eliminated rows' recovered backwards)
    satisfy the uncondensed QP's KKT conditions at a measured state off the plan."""
    rti, nlp, n = rh.rti, rh.nlp, rh.scenario.hybrid.applied
    assert isinstance(rti.form, CondensedQP) and rti.qpsol == "daqp"
    w_bar, lw_bar, lg_bar = (np.asarray(v, float).ravel() for v in nlp.shift(first.w, first.lam_w, first.lam_g, n, t0=0.5))
    x = w_bar[nlp.x_slice(0)] + np.array([0.02, -0.03, 0.002, -0.001])
    d, lam_w, lam_g = (np.asarray(v, float).ravel() for v in rti.iterate(x, w_bar, lw_bar, lg_bar, 0.5))
    d = d - w_bar
    stationarity, primal = qp_kkt(rti, w_bar, lg_bar, 0.5, x, d, lam_w, lam_g)
    assert stationarity < 1e-6 and primal < 1e-8
    np.testing.assert_allclose(d[nlp.x_slice(0)], x - w_bar[nlp.x_slice(0)], atol=1e-12)  # x_0 is the measurement


def test_more_sqp_steps_then_the_least_violated_plan_held(rh, first, monkeypatch):
    """With bounds no step meets, the update takes RTI_MAX_STEPS SQP steps (each linearised at the last)
    and holds the least violated one's plan (rti_step = -1) when its violation is within RTI_APPLY_TOL;
    with that bound negative too, it runs the full solve."""
    sc, nlp, n = rh.scenario, rh.nlp, rh.scenario.hybrid.applied
    x1 = first.states[n] + np.array([0.01, -0.02, 0.001, 0.0])
    ws, lws, lgs = nlp.shift(first.w, first.lam_w, first.lam_g, n, t0=0.5)
    kkt, point, steps = nlp.kkt_function(), (ws, lws, lgs), []
    for _ in range(rti_module.RTI_MAX_STEPS):  # the steps by hand
        point = rh.rti.iterate(x1, *point, 0.5)
        viol = float(kkt(point[0], rh.parameters(x1, 0.5, np.asarray(ws).ravel()[nlp.previous_slice(0)]), *point[1:])[0])
        steps.append((viol, np.asarray(point[0]).ravel()))
    viol, w = min(steps, key=lambda s: s[0])
    monkeypatch.setattr(rti_module, "RTI_PRIMAL_TOL", -1.0)
    held = SoundRH(sc)
    out = held.function(x1, first.w, first.lam_w, first.lam_g, 1, 0.5)
    assert int(out[8]) == -1 and int(out[5]) == 1
    np.testing.assert_allclose(np.asarray(out[2]).ravel(), np.asarray(w).ravel(), atol=1e-9)
    monkeypatch.setattr(rti_module, "RTI_APPLY_TOL", -1.0)
    full = SoundRH(sc).function(x1, first.w, first.lam_w, first.lam_g, 1, 0.5)
    ws = np.asarray(ws).ravel()
    ref = nlp.solve(rh.parameters(x1, 0.5, ws[nlp.previous_slice(0)]), nlp.with_initial_state(ws, x1), lws, lgs, warm=True)
    assert int(full[8]) == 0 and ref.success
    np.testing.assert_allclose(np.asarray(full[2]).ravel(), ref.w, atol=1e-9)


def test_the_capture_qp_is_condensed_with_its_final_time_a_variable(rh):
    form = rh.capture.rti.form
    nlp = rh.capture.nlp
    assert isinstance(form, CondensedQP) and form.free == [final_time_index(nlp)]
    assert form.n_u == 1 + nlp.N * nlp.nu


def line_plan(nlp, T, previous):
    """A plan whose states are affine in the node index (x_k = a + b k) and whose control k is (k, -k, 2k)."""
    a, b = np.array([1.0, 2.0, 0.5, -0.5]), np.array([3.0, -1.0, 0.25, 0.125])
    states = np.array([a + b * k for k in range(nlp.N + 1)])
    controls = np.array([[k, -k, 2 * k][:nlp.nu] for k in range(nlp.N)], float)
    return nlp.pack(states, controls, T, previous), a, b, controls


@pytest.mark.parametrize("n", [1, 3, 6])
def test_retimed_plan_moves_the_nodes_to_the_fractional_old_ones(rh, n):
    """States affine in the node index are retimed exactly: node k at j_k = n + k (N - n)/N; the controls
    are those of the interval holding the midpoint; u_{-1} the last applied; numbers and symbols agree."""
    cap, nlp = rh.capture, rh.capture.nlp
    N, T = nlp.N, 2.0
    w, a, b, controls = line_plan(nlp, T, np.zeros(nlp.n_prev))
    lam_w, lam_g = np.arange(nlp.nw, dtype=float), np.arange(nlp.ng, dtype=float)
    out, lw, lg = retimed_plan(nlp, cap.rti.stage_rows, w, lam_w, lam_g, n, 0.25)
    states, new_controls, T_new = nlp.unpack(out)
    assert T_new == pytest.approx(T * (N - n) / N)
    j = n + np.arange(N + 1) * (N - n) / N
    np.testing.assert_allclose(states, a + b * j[:, None], atol=1e-12)
    mid = np.minimum(np.floor((j[:-1] + j[1:]) / 2), N - 1).astype(int)
    np.testing.assert_allclose(new_controls, controls[mid])
    np.testing.assert_allclose(out[nlp.previous_slice(0)], controls[n - 1])
    syms = [ca.MX.sym(s, m) for s, m in (("w", nlp.nw), ("lw", nlp.nw), ("lg", nlp.ng), ("n", 1))]
    f = ca.Function("r", syms, list(retimed_plan(nlp, cap.rti.stage_rows, *syms[:3], syms[3], 0.25)))
    for number, symbol in zip((out, lw, lg), f(w, lam_w, lam_g, n)):
        np.testing.assert_array_equal(np.asarray(symbol).ravel(), number)


def test_capture_guess_is_one_function_for_numbers_and_symbols(rh):
    cap, nlp = rh.capture, rh.capture.nlp
    rng = np.random.default_rng(1)
    x, w_last, w_plan = rng.normal(size=4), rng.normal(size=nlp.nw), rng.normal(size=rh.nlp.nw)
    w_last[final_time_index(nlp)] = 1.7
    prev = rng.normal(size=nlp.n_prev)
    syms = [ca.MX.sym(s, m) for s, m in (("x", 4), ("wl", nlp.nw), ("h", 1), ("wp", rh.nlp.nw), ("l", 1), ("u", nlp.n_prev))]
    f = ca.Function("g", syms, [capture_guess(cap, rh.nlp, *syms)])
    for has_last, T in ((1, 1.7 - rh.scenario.hybrid.step), (0, min(rh.scenario.hybrid.horizon + 0.8, cap.t_max))):
        number = capture_guess(cap, rh.nlp, x, w_last, bool(has_last), w_plan, 0.8, prev)
        np.testing.assert_array_equal(np.asarray(f(x, w_last, has_last, w_plan, 0.8, prev)).ravel(), number)
        states, _, t_f = nlp.unpack(number)
        assert t_f == pytest.approx(T) and np.array_equal(states[0], x)


def test_a_long_horizon_keeps_the_stage_structured_qp_and_its_step_solves_the_full_qp():
    """Beyond CONDENSE_MAX_NODES intervals the condensing's graph (N^2) is not built: the QP stays
    HPIPM's stage-structured one, and its step satisfies the full QP's KKT conditions too."""
    from apf_ocp.guidance.condensing import StageQP
    if not ca.has_conic("hpipm"):
        pytest.skip("no HPIPM in this CasADi")
    dt = 2.0 / (2 * rti_module.CONDENSE_MAX_NODES)  # a 2 s horizon in twice the condensed intervals
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               [*DEFAULT, f"hybrid.dt={dt}", f"hybrid.step={dt}"])
    rh = SoundRH(sc)
    rti, nlp = rh.rti, rh.nlp
    assert nlp.N == 2 * rti_module.CONDENSE_MAX_NODES and isinstance(rti.form, StageQP) and rti.qpsol == "hpipm"
    x0 = initial_state(sc)
    sol = nlp.solve(rh.parameters(x0), rh.first_guess(x0))
    assert sol.success
    w_bar, lw_bar, lg_bar = (np.asarray(v, float).ravel() for v in nlp.shift(sol.w, sol.lam_w, sol.lam_g, 1, t0=dt))
    x = w_bar[nlp.x_slice(0)] + np.array([0.02, 0.03, 0.002, -0.001])  # off the plan, into the river (y >= 0)
    d, lam_w, lam_g = (np.asarray(v, float).ravel() for v in rti.iterate(x, w_bar, lw_bar, lg_bar, dt))
    stationarity, primal = qp_kkt(rti, w_bar, lg_bar, dt, x, d - w_bar, lam_w, lam_g)
    assert stationarity < 1e-5 and primal < 1e-7
