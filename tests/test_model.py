"""The compiled model: dynamics against the vehicle equations, the RK4 ``step`` against
a tight independent integrator and against the closed-form EOM of Listing B.1."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import apf_ocp
from apf_ocp.world.vehicles import HeadingBoat, KinematicSailboat, Motorboat

from conftest import (MOTORBOAT_TOML, NO_SHRINK, SAILBOAT_TOML, integrate_tight, load_toml, parabolic_np,
                      thesis_current_np)

THESIS_BARS = ("stream.sandbars=[{xc = 80.0, yc = 40.0, sigma_x = 20.0, sigma_y = 10.0, u_max = 2.0}, "
               "{xc = 100.0, yc = 90.0, sigma_x = 30.0, sigma_y = 15.0, u_max = 2.5}, "
               "{xc = 100.0, yc = 140.0, sigma_x = 30.0, sigma_y = 10.0, u_max = 1.0}]")

_MODELS = {}


def model(name):
    if name not in _MODELS:
        if name == "motorboat_bars":
            sc = apf_ocp.load_scenario(MOTORBOAT_TOML, [THESIS_BARS, "stream.u_max=10"])
        elif name == "motorboat":
            sc = apf_ocp.load_scenario(MOTORBOAT_TOML)
        elif name == "sailboat":
            sc = apf_ocp.load_scenario(SAILBOAT_TOML)
        elif name == "sailboat_drag":
            sc = apf_ocp.load_scenario(SAILBOAT_TOML, ["apf.use_drag=true", "apf.sail_solve='delta_v'"])
        else:  # pragma: no cover
            raise KeyError(name)
        _MODELS[name] = apf_ocp.compile_model(sc)
    return _MODELS[name]


def _np(v):
    return np.asarray(v).ravel()


position = st.floats(0.0, 200.0)
water_velocity = st.floats(-10.0, 10.0)
accel = st.floats(-1.0, 1.0)


def _controls(name, c0, c1):
    """Map two unit draws in [-1, 1] into the vehicle's control box."""
    lo, hi = model(name).control_bounds()
    return np.array([lo[i] + (hi[i] - lo[i]) * (c + 1) / 2 for i, c in enumerate((c0, c1))])


# ------------------------------------------------------------------ dynamics = the equations

@given(x=position, y=position, vx=water_velocity, vy=water_velocity, ax=accel, ay=accel)
def test_motorboat_dynamics(x, y, vx, vy, ax, ay):
    m = model("motorboat_bars")
    data = {"stream": {"width": 200.0, "u_max": 10.0, "sandbars": load_toml(SAILBOAT_TOML)["stream"]["sandbars"]}}
    U, V = thesis_current_np(data, x, y)
    xdot = _np(m.dynamics(ca.DM([x, y, vx, vy]), ca.DM([ax, ay]), 0.0))
    np.testing.assert_allclose(xdot, [U + vx, V + vy, ax, ay], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(_np(m.ground_velocity(ca.DM([x, y, vx, vy]), ca.DM([ax, ay]), 0.0)), xdot[:2],
                               rtol=0, atol=0)


@given(x=position, y=position, vx=water_velocity, vy=water_velocity, c0=accel, c1=accel)
def test_sailboat_dynamics_eq_a1(x, y, vx, vy, c0, c1):
    """dvx/dt = W cos(theta - beta) cos(theta), dvy/dt = W cos(theta - beta) sin(theta) - D_y."""
    m = model("sailboat")
    theta, drag = _controls("sailboat", c0, c1)
    W, beta = 10.0, math.radians(130.0)
    U, V = thesis_current_np(load_toml(SAILBOAT_TOML), x, y)
    push = W * math.cos(theta - beta)
    ref = [U + vx, V + vy, push * math.cos(theta), push * math.sin(theta) - drag]
    np.testing.assert_allclose(_np(m.dynamics(ca.DM([x, y, vx, vy]), ca.DM([theta, drag]), 0.0)), ref,
                               rtol=1e-12, atol=1e-12)


def test_control_bounds():
    lo, hi = model("sailboat").control_bounds()
    assert lo == pytest.approx([math.radians(40.0), 0.0]) and hi == pytest.approx([math.radians(220.0), 2.0])
    lo, hi = model("motorboat").control_bounds()
    assert lo == [-1.0, -1.0] and hi == [1.0, 1.0]


def test_first_order_vehicles():
    wind = apf_ocp.Wind(10.0, 130.0)
    sc = apf_ocp.Scenario(name="k", current=apf_ocp.ParabolicStream(200.0, 10.0), vehicle=KinematicSailboat(),
                          start=(80.0, 0.0), goal=(120.0, 200.0), wind=wind)
    m = apf_ocp.compile_model(sc)
    theta = math.radians(100.0)
    push = 10.0 * math.cos(theta - math.radians(130.0))
    ref = [parabolic_np(50.0, 200.0, 10.0) + push * math.cos(theta), push * math.sin(theta)]   # Eq. 3.7
    np.testing.assert_allclose(_np(m.dynamics(ca.DM([30.0, 50.0]), ca.DM([theta]), 0.0)), ref, rtol=1e-13)
    sc = apf_ocp.Scenario(name="z", current=apf_ocp.Uniform(0.5, 0.0), vehicle=HeadingBoat(speed=2.0),
                          start=(0.0, 0.0), goal=(10.0, 10.0))
    m = apf_ocp.compile_model(sc)
    np.testing.assert_allclose(_np(m.dynamics(ca.DM([1.0, 1.0]), ca.DM([math.pi / 3]), 0.0)),
                               [0.5 + 2 * math.cos(math.pi / 3), 2 * math.sin(math.pi / 3)], rtol=1e-14)


def test_compile_model_is_cached_and_checks_its_argument():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML)
    assert apf_ocp.compile_model(sc) is apf_ocp.compile_model(sc)
    assert apf_ocp.compile_model(sc, 1.0) is not apf_ocp.compile_model(sc, 0.0)
    with pytest.raises(apf_ocp.ScenarioError):
        apf_ocp.compile_model("not a scenario")


# ------------------------------------------------------------------ RK4 step vs a tight integrator

def test_reference_integrators_agree():
    """The harness itself: CVODES (1e-14) and SciPy DOP853 (1e-13) agree to 1e-10 m."""
    from scipy.integrate import solve_ivp
    m = model("sailboat")
    x0, u = np.array([95.3, 127.9, -2.3, 9.7]), np.array([math.radians(100.0), 0.5])
    ref = solve_ivp(lambda t, x: _np(m.dynamics(x, u, 0.0)), (0.0, 0.5), x0, method="DOP853",
                    rtol=1e-13, atol=1e-13).y[:, -1]
    np.testing.assert_allclose(integrate_tight(m, x0, u, 0.5), ref, rtol=0, atol=1e-10)


#: the plant's stated accuracy (apf_ocp/model/model.py, RK4_SUBSTEPS): a step's error in m,
#: far below the reported digits; RK4's error grows as dt^5 per step
PLANT_TOL = {0.1: 1e-8, 0.5: 1e-6}


@pytest.mark.parametrize("dt", [0.1, 0.5])
@pytest.mark.parametrize("name", ["motorboat_bars", "sailboat"])
@settings(max_examples=40, phases=NO_SHRINK)
@given(x=position, y=position, vx=water_velocity, vy=water_velocity, c0=accel, c1=accel)
def test_rk4_step_matches_tight_integrator(name, dt, x, y, vx, vy, c0, c1):
    m = model(name)
    x0 = np.array([x, y, vx, vy])
    u = _controls(name, c0, c1)
    got = _np(m.step(ca.DM(x0), ca.DM(u), dt, 0.0))
    ref = integrate_tight(m, x0, u, dt)
    assert np.max(np.abs(got[:2] - ref[:2])) <= PLANT_TOL[dt], (got - ref)
    assert np.max(np.abs(got[2:] - ref[2:])) <= PLANT_TOL[dt], (got - ref)


@pytest.mark.parametrize("dt", [0.1, 0.5])
def test_rk4_step_matches_tight_integrator_on_thesis_sailboat_path(dt):
    """The states the thesis sailboat APF run visits (water speeds up to ~50 m/s)."""
    m = model("sailboat")
    r = apf_ocp.solve(m.scenario)
    X = np.c_[r.trajectory["x"], r.trajectory["y"], r.trajectory["vx_water"], r.trajectory["vy_water"]]
    U = np.c_[np.radians(r.controls["sail_angle_deg"]), r.controls["drag_y"]]
    worst = 0.0
    for k in range(0, len(U), 4):
        got = _np(m.step(ca.DM(X[k]), ca.DM(U[k]), dt, 0.0))
        worst = max(worst, float(np.max(np.abs(got[:2] - integrate_tight(m, X[k], U[k], dt)[:2]))))
    assert worst <= PLANT_TOL[dt]


def test_step_of_zero_length_is_identity():
    x0 = np.array([10.0, 20.0, 1.0, -2.0])
    np.testing.assert_array_equal(_np(model("sailboat").step(ca.DM(x0), ca.DM([1.0, 0.5]), 0.0, 0.0)), x0)


@given(x=position, y=position, vx=water_velocity, vy=water_velocity, ax=accel, ay=accel,
       dt=st.floats(0.01, 2.0))
def test_planner_step_without_current_is_exact_kinematics(x, y, vx, vy, ax, ay, dt):
    """current_knowledge = "none": the planner's boat moves as x + v dt + a dt^2/2 (RK4 is exact)."""
    m = model("motorboat")
    assert m.knowledge_scale == 0.0
    got = _np(m.planner_step(ca.DM([x, y, vx, vy]), ca.DM([ax, ay]), dt, 0.0))
    ref = [x + vx * dt + ax * dt ** 2 / 2, y + vy * dt + ay * dt ** 2 / 2, vx + ax * dt, vy + ay * dt]
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-11)


# ------------------------------------------------------------------ Listing B.1 closed-form EOM

def listing_b1_eom(r, vel, dv, Umax, h, dT, Dy=0.0):
    """Listing B.1 ``EOM`` (lines 188-207), transcribed: returns (R, V)."""
    x0, y0 = r
    u0, v0 = vel
    u = u0 + dv[0]
    v = v0 + dv[1]
    x = (x0 + dT * (u0 + (dT / 2) * dv[0] / dT)
         + (4 * Umax / (h ** 2)) * (dT ** 4 * ((Dy * v0) / 4 - (dv[1] / dT * v0) / 4)
                                    + h * (((dv[1] / dT) / 6 - Dy / 6) * dT ** 3 + (v0 * dT ** 2) / 2 + y0 * dT)
                                    - dT ** 3 * (v0 ** 2 / 3 - (Dy * y0) / 3 + (dv[1] / dT * y0) / 3)
                                    - dT * y0 ** 2
                                    - dT ** 5 * ((dv[1] ** 2 / dT ** 2) / 20 - (Dy * dv[1] / dT) / 10 + Dy ** 2 / 20)
                                    - dT ** 2 * v0 * y0))
    y = y0 + dT * (v0 + (dT / 2) * (dv[1] / dT - Dy))
    return np.array([x, y]), np.array([u, v])


def test_listing_b1_transcription_is_the_exact_solution():
    """Sanity check of the transcription: x(dT) = x0 + int (U(y(t)) + u0 + a_x t) dt by quadrature."""
    r, vel, a, dT, Umax, h = (37.0, 61.0), (1.5, -2.0), (0.3, 0.8), 0.7, 5.0, 200.0
    R, V = listing_b1_eom(r, vel, np.array(a) * dT, Umax, h, dT)
    t = np.linspace(0.0, dT, 20001)
    yt = r[1] + vel[1] * t + a[1] * t ** 2 / 2
    integrand = parabolic_np(yt, h, Umax) + vel[0] + a[0] * t
    x_quad = r[0] + np.sum((integrand[1:] + integrand[:-1]) / 2 * np.diff(t))
    assert R[0] == pytest.approx(x_quad, abs=1e-8)
    assert R[1] == pytest.approx(yt[-1], abs=1e-12)


@pytest.mark.parametrize("dt", [0.1, 0.5])
@settings(max_examples=60)
@given(x=position, y=position, vx=water_velocity, vy=water_velocity, ax=accel, ay=accel)
def test_motorboat_step_matches_listing_b1_closed_form(dt, x, y, vx, vy, ax, ay):
    m = model("motorboat")   # parabolic stream, U_max = 5, h = 200, no sandbars
    got = _np(m.step(ca.DM([x, y, vx, vy]), ca.DM([ax, ay]), dt, 0.0))
    R, V = listing_b1_eom((x, y), (vx, vy), np.array([ax, ay]) * dt, 5.0, 200.0, dt)
    np.testing.assert_allclose(got[:2], R, rtol=0, atol=1e-8)
    np.testing.assert_allclose(got[2:], V, rtol=0, atol=1e-12)
