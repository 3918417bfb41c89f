"""grad_phi and hess_phi (CasADi AD of the potentials) against analytic formulas and
central differences; the ellipse repulsion against Listing B.1's rep_grad_pot."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

import apf_ocp
from apf_ocp.world import potentials as P
from apf_ocp.world.vehicles import Motorboat

from conftest import MOTORBOAT_TOML

GOAL = (120.0, 200.0)
START = (80.0, 0.0)
Q_GEN = ((0.003, 0.001), (0.001, 0.002))     # symmetric positive definite, not diagonal
ZERO_Q = ((0.0, 0.0), (0.0, 0.0))             # switches the quadratic attraction off

pos = st.floats(min_value=-20.0, max_value=220.0, allow_nan=False)


def _scenario(apf, obstacles=()):
    return apf_ocp.Scenario(name="pot", current=apf_ocp.Uniform(0.0, 0.0), vehicle=Motorboat(),
                            start=START, goal=GOAL, apf=apf, obstacles=obstacles)


def _vec(fn, p):
    return np.asarray(fn(ca.DM(p))).ravel()


def _mat(fn, p):
    return np.asarray(fn(ca.DM(p)))


def _central_grad(fn, p, h):
    p = np.asarray(p, float)
    g = np.zeros(2)
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        g[i] = (float(fn(ca.DM(p + e))) - float(fn(ca.DM(p - e)))) / (2 * h)
    return g


def _central_jac(fn, p, h):
    p = np.asarray(p, float)
    J = np.zeros((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        J[:, j] = (_vec(fn, p + e) - _vec(fn, p - e)) / (2 * h)
    return J


def _close(a, b, tol=1e-6):
    """Relative to the size of the exact quantity (absolute below 1e-9)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.linalg.norm(a - b) <= tol * max(np.linalg.norm(a), 1e-9 / tol)


# ------------------------------------------------------------------ independent NumPy potentials

def quad_np(p, goal, Q):
    r = np.asarray(p) - np.asarray(goal)
    return 0.5 * r @ np.asarray(Q) @ r


def gaussian_np(p, goal, lam, sx, sy):
    r = np.asarray(p) - np.asarray(goal)
    return -lam * math.exp(-0.5 * ((r[0] / sx) ** 2 + (r[1] / sy) ** 2))


def harmonic_np(p, goal, lam, U, angle_deg, eps=1e-3):
    a = math.radians(angle_deg)
    r = np.asarray(p) - np.asarray(goal)
    return -U * (p[0] * math.cos(a) + p[1] * math.sin(a)) + lam / (2 * math.pi) * math.log(
        math.sqrt(r @ r + eps ** 2))


def ellipse_np(p, goal, c, radius, mu, Q, about_origin=False):
    p = np.asarray(p)
    d = (p - c) @ (p - c) / radius ** 2
    r = p if about_origin else p - np.asarray(goal)
    return mu * 0.5 * r @ np.asarray(Q) @ r / (d - 1)


def exponential_np(p, c, lam, N, sigma):
    r = np.asarray(p) - np.asarray(c)
    return lam * math.exp(-(r @ np.asarray(N) @ r) / sigma)


def inverse_np(p, c, lam, eps):
    r = np.asarray(p) - np.asarray(c)
    return lam / math.sqrt(r @ r + eps ** 2)


def rep_grad_pot_listing_b1(p, goal, c, radius, mu, Q, about_origin=False):
    """Listing B.1 rep_grad_pot, one obstacle:
    mu/((r-r_obs)'P_inv(r-r_obs)-1) * (I - P_inv (r-r_obs) r'/((r-r_obs)'P_inv(r-r_obs)-1)) * Q r,
    where the Listing's first r is the position and its r' ... Q r is the vector being attracted."""
    p = np.asarray(p, float)
    c = np.asarray(c, float)
    Pinv = np.eye(2) / radius ** 2
    r = p if about_origin else p - np.asarray(goal)
    d = (p - c) @ Pinv @ (p - c)
    return mu / (d - 1) * (np.eye(2) - np.outer(Pinv @ (p - c), r) / (d - 1)) @ np.asarray(Q) @ r


# ------------------------------------------------------------------ compiled models (one per case)

_MODELS: dict = {}


def model(name):
    if name not in _MODELS:
        if name == "quadratic":
            sc = _scenario(apf_ocp.APFSettings(attractive="quadratic", Q=Q_GEN))
        elif name == "gaussian":
            sc = _scenario(apf_ocp.APFSettings(attractive="gaussian", gaussian_lambda=150.0,
                                               gaussian_sigma=(60.0, 40.0)))
        elif name == "harmonic":
            sc = _scenario(apf_ocp.APFSettings(attractive="harmonic", harmonic_lambda=3.0,
                                               harmonic_uniform_speed=0.7, harmonic_uniform_angle_deg=35.0))
        elif name == "ellipse":
            sc = _scenario(apf_ocp.APFSettings(Q=ZERO_Q),
                           (P.EllipseRepulsive(100.0, 100.0, 20.0, mu=0.3, Q=Q_GEN),))
        elif name == "ellipse_origin":
            sc = _scenario(apf_ocp.APFSettings(Q=ZERO_Q),
                           (P.EllipseRepulsive(100.0, 100.0, 20.0, mu=0.3, Q=Q_GEN, about_origin=True),))
        elif name == "exponential":
            sc = _scenario(apf_ocp.APFSettings(Q=ZERO_Q),
                           (P.ExponentialRepulsive(110.0, 75.0, lam=5.0, N=((1.0, 0.2), (0.2, 0.5)), sigma=150.0),))
        elif name == "inverse":
            sc = _scenario(apf_ocp.APFSettings(Q=ZERO_Q),
                           (P.InverseDistanceRepulsive(90.0, 60.0, lam=40.0, eps=0.5),))
        elif name == "sum":
            sc = _scenario(apf_ocp.APFSettings(Q=Q_GEN),
                           (P.EllipseRepulsive(100.0, 100.0, 20.0, mu=0.3, Q=Q_GEN),
                            P.ExponentialRepulsive(110.0, 75.0, lam=5.0, N=((1.0, 0.2), (0.2, 0.5)), sigma=150.0),
                            P.InverseDistanceRepulsive(90.0, 60.0, lam=40.0, eps=0.5)))
        else:  # pragma: no cover
            raise KeyError(name)
        _MODELS[name] = apf_ocp.compile_model(sc)
    return _MODELS[name]


REFERENCE = {
    "quadratic": lambda p: quad_np(p, GOAL, Q_GEN),
    "gaussian": lambda p: gaussian_np(p, GOAL, 150.0, 60.0, 40.0),
    "harmonic": lambda p: harmonic_np(p, GOAL, 3.0, 0.7, 35.0),
    "ellipse": lambda p: ellipse_np(p, GOAL, np.array([100.0, 100.0]), 20.0, 0.3, Q_GEN),
    "ellipse_origin": lambda p: ellipse_np(p, GOAL, np.array([100.0, 100.0]), 20.0, 0.3, Q_GEN, True),
    "exponential": lambda p: exponential_np(p, (110.0, 75.0), 5.0, ((1.0, 0.2), (0.2, 0.5)), 150.0),
    "inverse": lambda p: inverse_np(p, (90.0, 60.0), 40.0, 0.5),
}
REFERENCE["sum"] = lambda p: (REFERENCE["quadratic"](p) + REFERENCE["ellipse"](p)
                              + REFERENCE["exponential"](p) + REFERENCE["inverse"](p))


def _away_from_singularities(name, p):
    p = np.asarray(p)
    if name in ("ellipse", "ellipse_origin", "sum"):
        assume(np.linalg.norm(p - [100.0, 100.0]) > 1.3 * 20.0)      # d > 1.69
    if name in ("inverse", "sum"):
        assume(np.linalg.norm(p - [90.0, 60.0]) > 5.0)
    if name == "harmonic":
        assume(np.linalg.norm(p - np.asarray(GOAL)) > 5.0)


# ------------------------------------------------------------------ quadratic: exact formulas

@settings(max_examples=100)
@given(x=pos, y=pos)
def test_quadratic_gradient_and_hessian_exact(x, y):
    m = model("quadratic")
    p = np.array([x, y])
    Q = np.asarray(Q_GEN)
    np.testing.assert_allclose(_vec(m.grad_phi, p), Q @ (p - GOAL), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(_mat(m.hess_phi, p), Q, rtol=1e-14, atol=0)
    assert float(m.phi(ca.DM(p))) == pytest.approx(quad_np(p, GOAL, Q), rel=1e-13, abs=1e-13)


@given(x=pos, y=pos, gx=pos, gy=pos)
def test_grad_phi_goal_takes_the_goal_as_input(x, y, gx, gy):
    m = model("quadratic")
    p, g = np.array([x, y]), np.array([gx, gy])
    got = np.asarray(m.grad_phi_goal(ca.DM(p), ca.DM(g))).ravel()
    np.testing.assert_allclose(got, np.asarray(Q_GEN) @ (p - g), rtol=1e-13, atol=1e-13)
    assert float(m.phi_goal(ca.DM(p), ca.DM(g))) == pytest.approx(quad_np(p, g, Q_GEN), rel=1e-13, abs=1e-13)


def test_thesis_quadratic_gradient_at_start():
    """Listing B.1: att_grad_pot = Q1 (r - B), Q1 = I/500, at A = (80, 0), B = (120, 200)."""
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML)
    m = apf_ocp.compile_model(sc)
    np.testing.assert_allclose(_vec(m.grad_phi, [80.0, 0.0]), [-40.0 / 500, -200.0 / 500], rtol=1e-14)
    np.testing.assert_allclose(_vec(m.grad_phi, [120.0, 200.0]), [0.0, 0.0], atol=1e-15)


# ------------------------------------------------------------------ every potential: value, FD

ALL = ["quadratic", "gaussian", "harmonic", "ellipse", "ellipse_origin", "exponential", "inverse", "sum"]


@pytest.mark.parametrize("name", ALL)
@settings(max_examples=50)
@given(x=pos, y=pos)
def test_phi_matches_formula(name, x, y):
    _away_from_singularities(name, (x, y))
    got = float(model(name).phi(ca.DM([x, y])))
    ref = REFERENCE[name]((x, y))
    assert got == pytest.approx(ref, rel=1e-11, abs=1e-12)


@pytest.mark.parametrize("name", ALL)
@settings(max_examples=50)
@given(x=pos, y=pos)
def test_grad_phi_matches_central_differences(name, x, y):
    _away_from_singularities(name, (x, y))
    m = model(name)
    p = np.array([x, y])
    g = _vec(m.grad_phi, p)
    fd = _central_grad(m.phi, p, 1e-3)
    assert _close(g, fd), (g, fd)
    # and of the independent NumPy potential (not only self-consistency)
    fd_ref = _central_grad(lambda q: REFERENCE[name](np.asarray(q).ravel()), p, 1e-3)
    assert _close(g, fd_ref), (g, fd_ref)


@pytest.mark.parametrize("name", ALL)
@settings(max_examples=50)
@given(x=pos, y=pos)
def test_hess_phi_matches_central_differences_of_grad(name, x, y):
    _away_from_singularities(name, (x, y))
    m = model(name)
    p = np.array([x, y])
    H = _mat(m.hess_phi, p)
    fd = _central_jac(m.grad_phi, p, 1e-3)
    assert _close(H, fd), (H, fd)
    assert np.allclose(H, H.T, rtol=1e-12, atol=1e-15)


def test_hessians_at_known_points():
    # Gaussian at the goal: H = lam * diag(1/sx^2, 1/sy^2)
    H = _mat(model("gaussian").hess_phi, GOAL)
    np.testing.assert_allclose(H, np.diag([150.0 / 60.0 ** 2, 150.0 / 40.0 ** 2]), rtol=1e-12)
    # harmonic sink: grad = lam/(2 pi) r/(|r|^2 + eps^2) - U (cos a, sin a)
    p = np.array([100.0, 150.0])
    r = p - GOAL
    a = math.radians(35.0)
    ref = 3.0 / (2 * math.pi) * r / (r @ r + 1e-6) - 0.7 * np.array([math.cos(a), math.sin(a)])
    np.testing.assert_allclose(_vec(model("harmonic").grad_phi, p), ref, rtol=1e-12)
    # inverse distance: grad = -lam (p - c) / (|p - c|^2 + eps^2)^1.5
    c = np.array([90.0, 60.0])
    q = np.array([70.0, 30.0])
    ref = -40.0 * (q - c) / ((q - c) @ (q - c) + 0.25) ** 1.5
    np.testing.assert_allclose(_vec(model("inverse").grad_phi, q), ref, rtol=1e-12)
    # exponential: grad = -2 lam/sigma exp(...) N (p - c)
    c = np.array([110.0, 75.0])
    N = np.array([[1.0, 0.2], [0.2, 0.5]])
    ref = -2.0 / 150.0 * exponential_np(q, c, 5.0, N, 150.0) * (N @ (q - c))
    np.testing.assert_allclose(_vec(model("exponential").grad_phi, q), ref, rtol=1e-12)


# ------------------------------------------------------------------ Listing B.1 rep_grad_pot

@pytest.mark.parametrize("about_origin", [False, True])
@settings(max_examples=80)
@given(x=pos, y=pos)
def test_ellipse_gradient_equals_listing_b1_rep_grad_pot(about_origin, x, y):
    name = "ellipse_origin" if about_origin else "ellipse"
    c = np.array([100.0, 100.0])
    p = np.array([x, y])
    assume(np.linalg.norm(p - c) > 1.05 * 20.0)
    got = _vec(model(name).grad_phi, p)
    ref = rep_grad_pot_listing_b1(p, GOAL, c, 20.0, 0.3, Q_GEN, about_origin)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-13)


def test_ellipse_from_toml_uses_apf_Q_and_listing_formula(motorboat_data):
    import copy
    data = copy.deepcopy(motorboat_data)
    data["obstacles"] = [{"type": "ellipse", "xc": 110.0, "yc": 50.0, "radius": 30.0, "mu": 0.2}]
    sc = apf_ocp.scenario_from_dict(data)
    (obst,) = sc.obstacles
    assert isinstance(obst, P.EllipseRepulsive)
    np.testing.assert_allclose(np.asarray(obst.Q, float), np.eye(2) / 500)
    m = apf_ocp.compile_model(sc)
    p = np.array([40.0, 20.0])
    Q1 = np.eye(2) / 500
    total = Q1 @ (p - GOAL) + rep_grad_pot_listing_b1(p, GOAL, [110.0, 50.0], 30.0, 0.2, Q1)
    np.testing.assert_allclose(_vec(m.grad_phi, p), total, rtol=1e-12)


def test_ellipse_repulsion_vanishes_at_goal():
    np.testing.assert_allclose(_vec(model("ellipse").grad_phi, GOAL), [0.0, 0.0], atol=1e-15)
    assert float(model("ellipse").phi(ca.DM(GOAL))) == 0.0
