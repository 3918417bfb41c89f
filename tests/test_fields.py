"""The compiled ``current`` Function against Eq. 3.1-3.4 written independently in NumPy,
and the other field types (Uniform, LinearShear, ExpressionField, a user callable)."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import apf_ocp
from apf_ocp.world import fields as F
from apf_ocp.world.vehicles import Motorboat

from conftest import MOTORBOAT_TOML, SAILBOAT_TOML, load_toml, parabolic_np, sandbar_np, thesis_current_np

coord = st.floats(min_value=-50.0, max_value=250.0, allow_nan=False)


def _eval(fn, x, y):
    return np.asarray(fn(ca.DM([x, y]), 0.0)).ravel()


@pytest.fixture(scope="module")
def sail_model():
    return apf_ocp.compile_model(apf_ocp.load_scenario(SAILBOAT_TOML))


@pytest.fixture(scope="module")
def motor_model():
    return apf_ocp.compile_model(apf_ocp.load_scenario(MOTORBOAT_TOML))


# ------------------------------------------------------------------ thesis stream, Eq. 3.1-3.4

@settings(max_examples=100)
@given(x=coord, y=st.floats(0.0, 200.0))
def test_thesis_current_with_sandbars_matches_eq_3_1_to_3_4(sail_model, sailboat_data, x, y):
    u_ref, v_ref = thesis_current_np(sailboat_data, x, y)
    u, v = _eval(sail_model.current, x, y)
    assert u == pytest.approx(u_ref, rel=1e-12, abs=1e-12)
    assert v == 0.0 and v_ref == 0.0


def test_thesis_current_at_hand_picked_points(sail_model):
    # Table 3.1: h = 200, U_max = 10; sandbar 1 at (80, 40), sx 20, sy 10, peak 2.
    h, umax = 200.0, 10.0
    # centre line, far downstream of all sandbars: exactly U_max
    assert _eval(sail_model.current, 1e4, 100.0)[0] == pytest.approx(umax, abs=1e-12)
    # banks (far from sandbars): zero
    assert _eval(sail_model.current, -1e4, 0.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert _eval(sail_model.current, -1e4, h)[0] == pytest.approx(0.0, abs=1e-12)
    # on sandbar 1's centre: 4*10*40*160/200^2 = 6.4 plus 2 plus the tails of bars 2 and 3
    tail2 = 2.5 * math.exp(-((80 - 100) ** 2 / (2 * 30 ** 2) + (40 - 90) ** 2 / (2 * 15 ** 2)))
    tail3 = 1.0 * math.exp(-((80 - 100) ** 2 / (2 * 30 ** 2) + (40 - 140) ** 2 / (2 * 10 ** 2)))
    assert _eval(sail_model.current, 80.0, 40.0)[0] == pytest.approx(6.4 + 2.0 + tail2 + tail3, rel=1e-13)


@given(x=coord, y=st.floats(0.0, 200.0))
def test_motorboat_current_is_pure_parabola(motor_model, x, y):
    u, v = _eval(motor_model.current, x, y)
    assert u == pytest.approx(parabolic_np(y, 200.0, 5.0), rel=1e-12, abs=1e-12)
    assert v == 0.0


@given(x=st.floats(0.0, 200.0), y=st.floats(1.0, 199.0))
def test_current_jacobian_matches_analytic_derivative(sail_model, sailboat_data, x, y):
    s = sailboat_data["stream"]
    h, umax = s["width"], s["u_max"]
    dudx = 0.0
    dudy = 4 * umax * (h - 2 * y) / h ** 2
    for b in s["sandbars"]:
        g = sandbar_np(x, y, b["xc"], b["yc"], b["sigma_x"], b["sigma_y"], b["u_max"])
        dudx += -g * (x - b["xc"]) / b["sigma_x"] ** 2
        dudy += -g * (y - b["yc"]) / b["sigma_y"] ** 2
    J = np.asarray(sail_model.current_jacobian(ca.DM([x, y]), 0.0))
    assert J[0, 0] == pytest.approx(dudx, rel=1e-10, abs=1e-12)
    assert J[0, 1] == pytest.approx(dudy, rel=1e-10, abs=1e-12)
    assert np.all(J[1] == 0.0)


def test_planner_current_is_scaled_true_current():
    sc = apf_ocp.load_scenario(SAILBOAT_TOML, ["apf.current_knowledge=0.25"])
    model = apf_ocp.compile_model(sc)
    assert model.knowledge_scale == 0.25
    for x, y in [(80, 40), (100, 90), (10, 150)]:
        np.testing.assert_allclose(_eval(model.planner_current, x, y), 0.25 * _eval(model.current, x, y),
                                   rtol=1e-14, atol=1e-14)
    none = apf_ocp.compile_model(apf_ocp.load_scenario(SAILBOAT_TOML))  # current_knowledge = "none"
    assert np.all(_eval(none.planner_current, 80.0, 40.0) == 0.0)


def test_field_classes_direct():
    xs = ca.SX.sym("x"), ca.SX.sym("y")
    stream = F.ParabolicStream(width=50.0, u_max=3.0)
    bar = F.Sandbar(xc=10.0, yc=20.0, sigma_x=4.0, sigma_y=5.0, u_max=1.5)
    total = stream + bar
    assert isinstance(total, F.SumField)
    fn = ca.Function("f", list(xs), list(total.velocity(*xs, 0.0)))
    for x, y in [(0.0, 0.0), (10.0, 20.0), (13.0, 31.0)]:
        u, v = (float(o) for o in fn(x, y))
        assert u == pytest.approx(parabolic_np(y, 50.0, 3.0) + sandbar_np(x, y, 10, 20, 4, 5, 1.5), rel=1e-13)
        assert v == 0.0


# ------------------------------------------------------------------ other field types

def _scenario(current, **kw):
    kw.setdefault("start", (0.0, 0.0))
    kw.setdefault("goal", (10.0, 10.0))
    return apf_ocp.Scenario(name="t", current=current, vehicle=Motorboat(accel_max=1.0), **kw)


@given(x=coord, y=coord)
def test_uniform_current(x, y):
    model = _uniform_model()
    assert list(_eval(model.current, x, y)) == pytest.approx([1.25, -0.75], abs=1e-15)


_UNIFORM = {}


def _uniform_model():
    if "m" not in _UNIFORM:
        _UNIFORM["m"] = apf_ocp.compile_model(_scenario(apf_ocp.Uniform(1.25, -0.75)))
    return _UNIFORM["m"]


def test_uniform_current_has_zero_jacobian():
    J = np.asarray(_uniform_model().current_jacobian(ca.DM([3.0, 4.0]), 0.0))
    assert np.all(J == 0.0)


@pytest.mark.parametrize("u0,rate", [(0.0, 0.1), (2.0, -0.05), (-1.0, 0.0)])
def test_linear_shear_current(u0, rate):
    model = apf_ocp.compile_model(_scenario(apf_ocp.LinearShear(u0=u0, rate=rate)))
    for x, y in [(0.0, 0.0), (5.0, 3.0), (-7.0, 120.0)]:
        u, v = _eval(model.current, x, y)
        assert u == pytest.approx(u0 + rate * y, abs=1e-14)
        assert v == 0.0
    J = np.asarray(model.current_jacobian(ca.DM([1.0, 2.0]), 0.0))
    np.testing.assert_allclose(J, [[0.0, rate], [0.0, 0.0]], atol=1e-15)


@given(x=st.floats(-3, 3), y=st.floats(-3, 3))
def test_expression_field_python(x, y):
    model = _expr_model()
    u, v = _eval(model.current, x, y)
    assert u == pytest.approx(0.5 * y * (1 - y), rel=1e-13, abs=1e-15)
    assert v == pytest.approx(math.sin(x) * math.exp(-y ** 2) - 0.1, rel=1e-12, abs=1e-14)


_EXPR = {}


def _expr_model():
    if "m" not in _EXPR:
        field = apf_ocp.ExpressionField(u="0.5*y*(1 - y)", v="sin(x)*exp(-y**2) - 0.1")
        _EXPR["m"] = apf_ocp.compile_model(_scenario(field))
    return _EXPR["m"]


def test_expression_field_from_toml_dict(motorboat_data):
    import copy
    data = copy.deepcopy(motorboat_data)
    data["stream"] = {"profile": "expression", "width": 200.0, "u": "0.5*y*(1 - y)", "v": "0.01*x"}
    sc = apf_ocp.scenario_from_dict(data)
    assert sc.width == 200.0
    model = apf_ocp.compile_model(sc)
    for x, y in [(80.0, 0.0), (100.0, 0.5), (3.0, 150.0)]:
        u, v = _eval(model.current, x, y)
        assert u == pytest.approx(0.5 * y * (1 - y), rel=1e-13, abs=1e-15)
        assert v == pytest.approx(0.01 * x, rel=1e-13)


def _user_current(x, y):
    return ca.sin(0.1 * x) * y, ca.cos(y) - 0.5 * x


@given(x=st.floats(-100, 100), y=st.floats(-100, 100))
def test_user_callable_current_without_banks(x, y):
    model = _user_model()
    assert model.scenario.width is None
    u, v = _eval(model.current, x, y)
    assert u == pytest.approx(math.sin(0.1 * x) * y, rel=1e-12, abs=1e-12)
    assert v == pytest.approx(math.cos(y) - 0.5 * x, rel=1e-12, abs=1e-12)
    # the dynamics use the same current: ground velocity = current + velocity through water
    xdot = np.asarray(model.dynamics(ca.DM([x, y, 0.3, -0.2]), ca.DM([0.1, 0.2]), 0.0)).ravel()
    np.testing.assert_allclose(xdot, [u + 0.3, v - 0.2, 0.1, 0.2], rtol=1e-12, atol=1e-12)


_USER = {}


def _user_model():
    if "m" not in _USER:
        # start below y = 0: legal, because a callable current has no banks
        sc = apf_ocp.Scenario(name="user", current=_user_current, vehicle=Motorboat(),
                              start=(0.0, -30.0), goal=(50.0, 400.0))
        assert isinstance(sc.current, apf_ocp.UserField)
        _USER["m"] = apf_ocp.compile_model(sc)
    return _USER["m"]


def test_user_callable_lambda_in_scenario():
    sc = apf_ocp.Scenario(name="lam", current=lambda x, y: (0.2 * y, 0.0 * x), vehicle=Motorboat(),
                          start=(0.0, 0.0), goal=(1.0, 1.0))
    model = apf_ocp.compile_model(sc)
    assert list(_eval(model.current, 7.0, 3.0)) == pytest.approx([0.6, 0.0], abs=1e-15)


def test_user_callable_that_fails_is_a_scenario_error():
    def bad(x, y):
        raise RuntimeError("boom")   # the user's code fails while being traced
    sc = apf_ocp.Scenario(name="bad", current=bad, vehicle=Motorboat(), start=(0.0, 0.0), goal=(1.0, 1.0))
    with pytest.raises(apf_ocp.ScenarioError, match="current"):
        apf_ocp.compile_model(sc)


def test_user_callable_using_math_is_a_scenario_error():
    """math.sin of a CasADi symbol silently gives NaN; that must not become the current."""
    sc = apf_ocp.Scenario(name="bad", current=lambda x, y: (math.sin(x), 0.0 * y), vehicle=Motorboat(),
                          start=(0.0, 0.0), goal=(1.0, 1.0))
    try:
        model = apf_ocp.compile_model(sc)
    except apf_ocp.ScenarioError as err:
        assert "current" in str(err)
    else:
        assert np.all(np.isfinite(_eval(model.current, 1.0, 2.0)))


def test_user_callable_wrong_shape_is_a_scenario_error():
    sc = apf_ocp.Scenario(name="bad", current=lambda x, y: x, vehicle=Motorboat(), start=(0.0, 0.0),
                          goal=(1.0, 1.0))
    with pytest.raises(apf_ocp.ScenarioError, match="pair"):
        apf_ocp.compile_model(sc)


def test_non_callable_current_is_rejected():
    with pytest.raises(apf_ocp.ScenarioError, match="current"):
        apf_ocp.Scenario(name="bad", current=3.0, vehicle=Motorboat(), start=(0.0, 0.0), goal=(1.0, 1.0))


def test_wind_vector():
    w = apf_ocp.Wind(speed=10.0, direction_deg=130.0)
    wx, wy = w.vector()
    assert wx == pytest.approx(10 * math.cos(math.radians(130)), rel=1e-15)
    assert wy == pytest.approx(10 * math.sin(math.radians(130)), rel=1e-15)
    assert math.hypot(wx, wy) == pytest.approx(10.0)
