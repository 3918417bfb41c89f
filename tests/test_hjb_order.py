"""The time-to-go field's order of accuracy (issue 24, part 4): the goal's cone factored out of the
semi-Lagrangian scheme (a clean first order) and Richardson extrapolation on every other node
(second order where T is smooth), against Zermelo's closed form for a linear shear current
(Betts's problem: u = -y) and Betts's published minimum time."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

import apf_ocp
from apf_ocp.zermelo import hjb
from apf_ocp.zermelo.hjb import UNREACHABLE, ZermeloGrid, interpolate, solve_zermelo

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from time_to_go_speed import BETTS_START, BETTS_T, betts_scenario  # noqa: E402

#: points of Betts's box where T is smooth (away from the goal and from where characteristics meet)
POINTS = np.array([(3.5, -1.8), (-1.0, 0.5), (4.5, 0.5), (2.0, -1.0), (-1.5, -1.0), (1.5, 0.8), (5.0, -0.5),
                   (3.0, 1.0), (-1.0, -0.8)])


def shear_time(x0, y0, w, speed=1.0):
    """The least time [s] from (x0, y0) to the origin in the current (w y, 0) at ``speed``: on an
    extremal tan(theta) = tan(theta0) - w t (the heading never crosses +-pi/2), so y - y0 =
    -(V/w) (sec theta - sec theta0) and x integrates in closed form (ln|sec + tan| and
    sec tan + ln|sec + tan|); a root in theta0 of the x residual, the least positive time."""
    def log_sec(th):
        return math.log(abs(1 / math.cos(th) + math.tan(th)))

    def cube(th):
        return math.tan(th) / math.cos(th) + log_sec(th)
    best = math.inf
    for lo in (-math.pi / 2, math.pi / 2):
        for sign in (1.0, -1.0):
            def residual(th0, full=False):
                sec0 = 1 / math.cos(th0)
                secf = sec0 + w * y0 / speed
                if abs(secf) < 1 or secf * sec0 < 0:
                    return math.nan
                tanf = sign * math.sqrt(secf * secf - 1)
                thf = math.atan(tanf) + (0.0 if secf > 0 else math.pi)
                t = (math.tan(th0) - tanf) / w
                x = (x0 - speed / w * (log_sec(thf) - log_sec(th0)) + (w * y0 + speed * sec0) * t
                     + speed / (2 * w) * (cube(thf) - cube(th0)))
                return (x, t) if full else x
            grid = np.linspace(lo + 1e-6, lo + math.pi - 1e-6, 4001)
            r = np.array([residual(t) for t in grid])
            for k in np.flatnonzero(np.isfinite(r[:-1]) & np.isfinite(r[1:]) & (r[:-1] * r[1:] < 0)):
                th0 = brentq(residual, grid[k], grid[k + 1], xtol=1e-14)
                x, t = residual(th0, full=True)
                if t > 0 and abs(x) < 1e-9:  # a root, not a sign change across a pole
                    best = min(best, t)
    return best


def betts_grid(n):
    x = np.linspace(-1.97, 5.47, n)
    y = np.linspace(-3.77, 1.97, int(round((n - 1) * 5.74 / 7.44)) + 1)
    X, Y = np.meshgrid(x, y)
    return ZermeloGrid(x, y, -Y, 0.0 * X, 1.0, (0.0, 0.0))


def errors(n, extrapolate, exact):
    grid = betts_grid(n)
    T, info = solve_zermelo(grid, tol=1e-11, extrapolate=extrapolate)
    assert info["converged"] and info["cone"]
    x, y = grid.x, grid.y
    value = interpolate(T, x[0], y[0], x[1] - x[0], y[1] - y[0], POINTS[:, 0], POINTS[:, 1])
    return float(np.max(np.abs(value - exact) / exact))


def test_the_closed_form_reproduces_betts_minimum_time():
    assert abs(shear_time(*BETTS_START, -1.0) - BETTS_T) < 1e-5


def test_the_extrapolated_field_is_second_order_and_the_plain_one_first_order_in_a_shear():
    exact = np.array([shear_time(px, py, -1.0) for px, py in POINTS])
    assert np.all(np.isfinite(exact))
    plain = [errors(n, False, exact) for n in (51, 101, 201)]
    second = [errors(n, True, exact) for n in (101, 201, 401)]  # the 51-node grid's coarse one is pre-asymptotic
    for coarse, fine in zip(plain, plain[1:]):
        assert 1.7 <= coarse / fine <= 2.4, plain  # the cone factored out: a clean first order
    for coarse, fine in zip(second, second[1:]):
        assert coarse / fine >= 3.0, second  # second order: about 4x per halving
    assert second[-1] < plain[-1] / 8


def test_betts_at_the_default_resolution_is_within_0_05_percent_on_the_grid_and_the_spline():
    ttg = apf_ocp.time_to_go(betts_scenario())
    assert ttg.info["extrapolated"] > 0.9 and ttg.info["cone"]
    x, y = ttg.x, ttg.y
    assert max(len(x), len(y)) == 201  # the default: 200 cells along the longer side
    T = np.where(np.isfinite(ttg.values), ttg.values, UNREACHABLE)
    on_grid = interpolate(T, x[0], y[0], x[1] - x[0], y[1] - y[0], np.array([BETTS_START[0]]),
                          np.array([BETTS_START[1]]))[0]
    assert abs(on_grid / BETTS_T - 1) < 5e-4
    assert abs(float(ttg(*BETTS_START)) / BETTS_T - 1) < 5e-4  # the spline (issue 25: it may ring near walls)


def test_factoring_the_cone_makes_a_uniform_current_nearly_exact(monkeypatch):
    x = np.linspace(-4.0, 4.0, 101)
    y = np.linspace(-3.0, 3.0, 76)
    X, Y = np.meshgrid(x, y)
    grid = ZermeloGrid(x, y, np.full(X.shape, 0.4), np.full(X.shape, 0.1), 1.0, (0.0, 0.0))
    exact = hjb.uniform_time(grid.speed_of, grid.goal, X, Y, grid.u, grid.v)  # the straight line is optimal: exact everywhere
    far = np.hypot(X, Y) > 1.0
    T, info = solve_zermelo(grid, tol=1e-11, extrapolate=False)
    factored = np.max(np.abs(T[far] - exact[far]) / exact[far])
    real = hjb.factored_cone

    def no_cone(grid):
        cone = real(grid)
        return dict(cone, on=False, nodes=np.zeros_like(cone["nodes"]))
    monkeypatch.setattr(hjb, "factored_cone", no_cone)
    T, off = solve_zermelo(grid, tol=1e-11, extrapolate=False)
    plain = np.max(np.abs(T[far] - exact[far]) / exact[far])
    assert info["cone"] and not off["cone"]
    assert factored < 3e-4 and factored < plain / 10


def test_the_cone_is_the_uniform_current_time_and_off_for_a_current_as_fast_as_the_boat():
    x = np.linspace(0.0, 10.0, 41)
    X, Y = np.meshgrid(x, x)
    grid = ZermeloGrid(x, x, np.full(X.shape, 0.3), np.full(X.shape, 0.1), 1.0, (7.0, 8.0))
    cone = hjb.factored_cone(grid)
    assert cone["on"]
    np.testing.assert_allclose(cone["nodes"], hjb.uniform_time(grid.speed_of, grid.goal, X, Y, grid.u, grid.v), rtol=1e-12, atol=1e-12)
    fast = ZermeloGrid(x, x, np.full(X.shape, 1.0), np.zeros(X.shape), 1.0, (7.0, 8.0))
    cone = hjb.factored_cone(fast)
    assert not cone["on"] and np.all(cone["nodes"] == 0.0)
    T, info = solve_zermelo(fast, extrapolate=False)
    assert not info["cone"] and info["converged"]
    inside = (7.0 - X >= np.abs(8.0 - Y)) & (X < 6.0)  # well inside the reachable half plane
    exact = hjb.uniform_time(fast.speed_of, fast.goal, X, Y, fast.u, fast.v)
    assert np.max(np.abs(T[inside] - exact[inside]) / exact[inside]) < 0.05  # unfactored: first order, h = 0.25 m
    assert np.all(T[X > 7.5] >= UNREACHABLE / 2)  # only from upstream


def test_extrapolation_keeps_the_exact_seeds_and_no_time_beats_the_straight_line():
    """Richardson leaves the goal's exact seeds (two cells) alone, and no extrapolated T is below
    the least time any path takes: the distance at the boat's speed plus the fastest current (a
    band of 1.5 m/s across a 1 m/s boat's goal once gave 0.0756 s where 0.1003 s is exact)."""
    x, y = np.linspace(0.0, 4.0, 41), np.linspace(0.0, 2.0, 21)
    X, Y = np.meshgrid(x, y)
    u = np.where(np.abs(Y - 1.0) < 0.5, 1.5, 0.0)
    grid = hjb.ZermeloGrid(x, y, u, 0.0 * X, 1.0, (2.0, 1.0))
    T, info = hjb.solve_zermelo(grid)
    plain, _ = hjb.solve_zermelo(grid, extrapolate=False)
    d = np.hypot(X - 2.0, Y - 1.0)
    seeds = d <= 2.0 * 0.1
    assert info["extrapolated"] > 0.5
    np.testing.assert_array_equal(T[seeds], plain[seeds])
    assert np.all(T >= d / (1.0 + 1.5) - 1e-12)


def test_a_grid_whose_arrays_disagree_is_refused_before_the_kernel_reads_them():
    from apf_ocp.errors import ScenarioError
    x, y = np.linspace(0.0, 4.0, 41), np.linspace(0.0, 2.0, 21)
    X, _ = np.meshgrid(x, y)
    good = dict(x=x, y=y, u=0.0 * X, v=0.0 * X, speed=1.0, goal=(2.0, 1.0))
    for key, bad in (("u", np.zeros((3, 3))), ("cost", np.ones((2, 2))), ("blocked", np.zeros((21, 40), bool))):
        with pytest.raises(ScenarioError, match=f"grid.{key}"):
            hjb.solve_zermelo(hjb.ZermeloGrid(**{**good, key: bad}))
    T, _ = hjb.solve_zermelo(hjb.ZermeloGrid(**good, cost=2.0))  # a scalar cost is every node's
    assert T[10, 0] == pytest.approx(2.0 * 2.0, rel=1e-6)
