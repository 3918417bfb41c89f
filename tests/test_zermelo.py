"""The minimum-time OCP against Zermelo's navigation problem, solved independently.

A boat of constant speed V through the water steers its heading th in a
current (u, v)(x, y):  x' = u + V cos th,  y' = v + V sin th;  minimise T from
A to B.  The OCP (HeadingBoat, 100 nodes, piecewise-constant heading) must
reproduce the analytic minimum times below to 5e-4 relative.

Reference 1 -- uniform current c = (cu, cv).  The costate is constant
(H does not depend on x), so the optimal heading is constant and the ground
velocity c + V e(th) is constant too: B - A = (c + V e) T, i.e.
|d - c T| = V T with d = B - A.  Squaring,

    (V^2 - |c|^2) T^2 + 2 (d . c) T - |d|^2 = 0,

whose positive root (|c| < V) is
T = (-(d . c) + sqrt((d . c)^2 + (V^2 - |c|^2) |d|^2)) / (V^2 - |c|^2), and
the heading is the direction of d - c T.

Reference 2 -- a current u(y) along x only.  With
H = 1 + lx (V cos th + u(y)) + ly V sin th, lx is constant (H has no x),
dH/dth = 0 gives ly = lx tan th, and H = 0 along a free-time optimum gives
1 + lx (V / cos th + u(y)) = 0, so

    V / cos th + u(y) = K   (a constant),   cos th(y) = V / (K - u(y)).

Heading monotonically in +y (sin th > 0), y is a time-like variable:
T = int_0^h dy / (V sin th(y)) and
dx = int_0^h (V cos th(y) + u(y)) / (V sin th(y)) dy.
K > V + max u gives cos th > 0 (the boat ends downstream of the pure drift
int u / V dy), K < min u - V gives cos th < 0 (upstream of it); K -> +-inf
is heading straight across.  K is found by brentq on dx(K) = target, with
the integrals by scipy.integrate.quad (epsabs = epsrel = 1e-13), cross-checked
by 200-point Gauss-Legendre.  The reference is then checked on its own: the
Euler-Lagrange heading equation th' = -cos^2 th u'(y) (from ly' = -dH/dy =
-lx u'(y) with ly = lx tan th), integrated forward from th(0) by DOP853,
must arrive at B at time T.

Cases: V = 1, h = 10, start (0, 0), goal (dx, 10); linear shear u = s y,
s = 0.05 (LinearShear(u0=0, rate=s), and the same as a user callable), drift
s h^2 / 2 = 2.5; parabolic stream u = 4 umax y (h - y) / h^2, umax = 0.5
(ParabolicStream(width=h, u_max=umax)), drift 2 umax h / 3 = 10/3.  Targets
dx = 6 (downstream of the drift) and dx = 0 (upstream of it).

Discretization: in all these currents y is linear in t over an interval of
constant heading, so u(y(t)) is a polynomial of degree <= 2 in t and RK4
(Simpson's rule on x, exact on y) integrates every piecewise-constant control
exactly.  The discrete OCP is therefore the continuous problem restricted to
piecewise-constant controls: its optimum can never be below the analytic
minimum (asserted, up to the solver's 1e-8 tolerance), and the default
ocp.substeps = 1 already suffices -- substeps = 4 is not needed.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

import apf_ocp
from apf_ocp.ocp import build_ocp, solve_problem
from apf_ocp.world.vehicles import HeadingBoat

from conftest import integrate_tight

NODES = 100
REL = 5e-4
V = 1.0
H = 10.0
SHEAR = 0.05
UMAX = 0.5
#: the NLP's feasibility/optimality tolerance is 1e-8; the discrete optimum may
#: exceed the continuous one but never undercut it by more than this
BELOW = 1e-6


# --------------------------------------------------------------------------- references


def uniform_reference(c, d, speed=V):
    """Closed-form minimum time and heading in a uniform current c over displacement d."""
    c, d = np.asarray(c, float), np.asarray(d, float)
    a = speed ** 2 - c @ c
    assert a > 0, "the reference needs |c| < V"
    dc = d @ c
    T = (-dc + math.sqrt(dc ** 2 + a * (d @ d))) / a
    assert T > 0
    heading = math.atan2(*(d - c * T)[::-1])
    return T, heading


def gauss_legendre(f, a, b, n=200):
    z, w = np.polynomial.legendre.leggauss(n)
    y = 0.5 * (b - a) * z + 0.5 * (a + b)
    return 0.5 * (b - a) * float(np.sum(w * np.array([f(yi) for yi in y])))


class ShearReference:
    """Zermelo's problem in a current u(y) along x: the first integral V / cos th + u = K."""

    def __init__(self, u, du, dx, height=H, speed=V):
        self.u, self.du, self.h, self.V = u, du, height, speed
        ys = np.linspace(0.0, height, 2001)
        us = np.array([u(y) for y in ys])
        self.drift = quad(lambda y: u(y) / speed, 0.0, height, epsabs=1e-13, epsrel=1e-13)[0]
        if dx > self.drift:   # cos th > 0 throughout
            lo, hi = speed + us.max() + 1e-3, 1e4
        else:                 # cos th < 0 throughout
            lo, hi = -1e4, us.min() - speed - 1e-3
        flo, fhi = self.dx_of(lo) - dx, self.dx_of(hi) - dx
        assert flo * fhi < 0, f"target dx = {dx} not bracketed by K in [{lo}, {hi}]"
        self.K = brentq(lambda K: self.dx_of(K) - dx, lo, hi, xtol=1e-14, rtol=1e-15, maxiter=400)
        self.dx = dx
        self.T = self._quad(lambda y: 1.0 / (self.V * self.sin(y)))

    def cos(self, y, K=None):
        K = self.K if K is None else K
        return self.V / (K - self.u(y))

    def sin(self, y, K=None):
        c = self.cos(y, K)
        return math.sqrt(1.0 - c * c)

    def heading(self, y):
        return math.atan2(self.sin(y), self.cos(y))

    def _quad(self, f):
        return quad(f, 0.0, self.h, epsabs=1e-13, epsrel=1e-13, limit=200)[0]

    def dx_of(self, K):
        return self._quad(lambda y: (self.V * self.cos(y, K) + self.u(y)) / (self.V * self.sin(y, K)))


def shear_u(y):
    return SHEAR * y


def shear_du(y):
    return SHEAR


def parabolic_u(y):
    return 4.0 * UMAX * y * (H - y) / H ** 2


def parabolic_du(y):
    return 4.0 * UMAX * (H - 2.0 * y) / H ** 2


PROFILES = {
    "shear": (shear_u, shear_du, lambda: apf_ocp.LinearShear(u0=0.0, rate=SHEAR)),
    "shear_callable": (shear_u, shear_du, lambda: (lambda x, y: (SHEAR * y, 0.0 * x))),
    "parabolic": (parabolic_u, parabolic_du, lambda: apf_ocp.ParabolicStream(width=H, u_max=UMAX)),
}
CASES = [("shear", 6.0), ("shear", 0.0), ("shear_callable", 6.0), ("parabolic", 6.0), ("parabolic", 0.0)]

_REFS: dict = {}


def reference(profile, dx):
    if (profile, dx) not in _REFS:
        u, du, _ = PROFILES[profile]
        _REFS[profile, dx] = ShearReference(u, du, dx)
    return _REFS[profile, dx]


def scenario(current, goal, start=(0.0, 0.0), **ocp):
    return apf_ocp.Scenario(name="zermelo", current=current, vehicle=HeadingBoat(speed=V), start=start,
                            goal=goal, ocp=apf_ocp.OCPSettings(nodes=NODES, **ocp),
                            mission=apf_ocp.Mission(finish="goal"), width=None)


def wrap(angle):
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


# --------------------------------------------------------------------------- the references themselves


def test_uniform_reference_closes_the_triangle():
    c, d = np.array([0.3, -0.4]), np.array([7.0, 3.0])
    T, th = uniform_reference(c, d)
    # the constant ground velocity c + V e(th) covers d in exactly T
    np.testing.assert_allclose((c + V * np.array([math.cos(th), math.sin(th)])) * T, d, rtol=0, atol=1e-12)
    # and no other constant heading does it faster: the time along d is min over headings
    # of |d| / (ground speed along d) subject to no cross-track drift -- check by brute force
    e = d / np.linalg.norm(d)
    n = np.array([-e[1], e[0]])
    # cross-track: c.n + V sin(phi) = 0 -> phi, along-track speed c.e + V cos(phi)
    phi = math.asin(-(c @ n) / V)
    assert T == pytest.approx(np.linalg.norm(d) / (c @ e + V * math.cos(phi)), rel=1e-13)


@pytest.mark.parametrize("profile, dx", [c for c in CASES if c[0] != "shear_callable"])
def test_shear_reference_is_an_extremal_reaching_the_goal(profile, dx):
    ref = reference(profile, dx)
    u, du, _ = PROFILES[profile]
    ys = np.linspace(0.0, H, 401)
    cos = np.array([ref.cos(y) for y in ys])
    # the case is what it claims to be: |cos th| < 1 and of one sign, sin th > 0
    assert np.all(np.abs(cos) < 1.0)
    assert np.all(cos > 0) if dx > ref.drift else np.all(cos < 0)
    # quadrature cross-check: adaptive quad and Gauss-Legendre agree
    T_gl = gauss_legendre(lambda y: 1.0 / (V * ref.sin(y)), 0.0, H)
    dx_gl = gauss_legendre(lambda y: (V * ref.cos(y) + u(y)) / (V * ref.sin(y)), 0.0, H)
    assert T_gl == pytest.approx(ref.T, rel=1e-12)
    assert dx_gl == pytest.approx(dx, abs=1e-10)
    # Euler-Lagrange heading equation th' = -cos^2(th) u'(y), integrated in time from th(0)
    th0 = math.atan2(ref.sin(0.0), ref.cos(0.0))

    def rhs(t, s):
        x, y, th = s
        return [V * math.cos(th) + u(y), V * math.sin(th), -math.cos(th) ** 2 * du(y)]
    sol = solve_ivp(rhs, (0.0, ref.T), [0.0, 0.0, th0], method="DOP853", rtol=1e-13, atol=1e-13)
    assert sol.success
    x_T, y_T, th_T = sol.y[:, -1]
    assert x_T == pytest.approx(dx, abs=1e-8)
    assert y_T == pytest.approx(H, abs=1e-8)
    # the first integral held along the way: V / cos th + u(y) = K at the end too
    assert V / math.cos(th_T) + u(y_T) == pytest.approx(ref.K, rel=1e-9)


# --------------------------------------------------------------------------- the OCP against them


UNIFORM = [((0.3, -0.4), (7.0, 3.0)), ((-0.5, 0.2), (4.0, -6.0))]


@pytest.mark.parametrize("c, d", UNIFORM)
@pytest.mark.parametrize("guess", ["auto", "line"])
def test_uniform_current_closed_form(c, d, guess):
    T, th = uniform_reference(c, d)
    sc = scenario(lambda x, y: (c[0] + 0.0 * x, c[1] + 0.0 * y), d, initial_guess=guess)
    assert sc.width is None
    res = apf_ocp.solve(sc, "ocp")
    assert res.status == "converged"
    assert abs(res.t_f - T) <= REL * T
    assert res.t_f >= T - BELOW
    # the optimal heading is constant and points along d - c T
    headings = np.radians(res.controls["heading_deg"])
    assert len(headings) == NODES
    assert np.max(np.abs(wrap(headings - th))) < 1e-4
    assert res.trajectory["x"][-1] == pytest.approx(d[0], abs=1e-6)
    assert res.trajectory["y"][-1] == pytest.approx(d[1], abs=1e-6)


@pytest.mark.parametrize("profile, dx", CASES)
@pytest.mark.parametrize("guess", ["auto", "line"])
def test_shear_current_first_integral(profile, dx, guess):
    ref = reference(profile, dx)
    current = PROFILES[profile][2]()
    res = apf_ocp.solve(scenario(current, (dx, H), initial_guess=guess), "ocp")
    assert res.status == "converged"
    assert abs(res.t_f - ref.T) <= REL * ref.T
    assert res.t_f >= ref.T - BELOW
    # the heading follows the law cos th(y) = V / (K - u(y)), taken at each interval's mid-y
    y = np.asarray(res.trajectory["y"])
    mid = 0.5 * (y[:-1] + y[1:])
    law = np.array([ref.heading(yi) for yi in mid])
    headings = np.radians(res.controls["heading_deg"])
    assert np.max(np.abs(wrap(headings - law))) < 1e-4


@pytest.mark.parametrize("profile, dx", [("shear", 6.0), ("parabolic", 0.0)])
def test_build_once_solve_problem(profile, dx):
    """The lower-level path: build_ocp + solve_problem, default and "line" guesses, and the
    open-loop check on the true plant agrees with the plan (the plan is exact)."""
    ref = reference(profile, dx)
    sc = scenario(PROFILES[profile][2](), (dx, H))
    problem = build_ocp(sc)
    assert problem.nodes == NODES
    best, sols = solve_problem(problem)
    assert best.success
    assert abs(best.t_f - ref.T) <= REL * ref.T
    assert best.t_f >= ref.T - BELOW
    np.testing.assert_allclose(best.states[0], [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(best.states[-1], [dx, H], atol=1e-7)
    line = build_ocp(sc, initial_guess="line")
    best_line, _ = solve_problem(line, starts=1)
    assert best_line.success
    assert abs(best_line.t_f - ref.T) <= REL * ref.T
    # re-integrate the plan's headings with a tight integrator on the compiled true dynamics
    x = np.array([0.0, 0.0])
    dt = best.t_f / NODES
    for u in best.controls:
        x = integrate_tight(problem.model, x, u, dt)
    np.testing.assert_allclose(x, [dx, H], atol=1e-6)
