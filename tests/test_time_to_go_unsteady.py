"""The time-to-go field in a current that changes in time (issue 24, part 2): T(x, y, t)
against the exact arrival time in a uniform current that reverses, its first-order
convergence, the steady case, its interpolant and cache, and the hybrid's time-to-go
terminal on a tidal channel against the OCP."""
from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.errors import ScenarioError
from apf_ocp.guidance.rti import RTI_PRIMAL_TOL
from apf_ocp.guidance.terminal import terminal_speed
from apf_ocp.world.vehicles import HeadingBoat
from apf_ocp.zermelo.field import cached_time_to_go, time_to_go
from apf_ocp.zermelo.hjb import ZermeloGrid, solve_zermelo
from apf_ocp.zermelo.problem import SWEEP_TOL
from apf_ocp.zermelo.unsteady import UnsteadyGrid, solve_unsteady

ROOT = Path(__file__).resolve().parents[1]
C0, PERIOD, V = 0.6, 40.0, 1.0  # the current's amplitude [m/s], its period [s], the boat's speed [m/s]
W = 2 * math.pi / PERIOD


def reversing(start=(-15.0, -10.0)):
    """A heading boat at 1 m/s in open water, the current c(t) = C0 cos(W t) along x everywhere."""
    current = apf_ocp.ExpressionField(f"{C0}*cos(2*pi*t/{PERIOD})", "0")
    return apf_ocp.Scenario(name="reversing", current=current, vehicle=HeadingBoat(speed=V), start=start,
                            goal=(0.0, 0.0), mission=apf_ocp.Mission(finish="goal"))


def exact_time(point, t0, goal=(0.0, 0.0)):
    """The first T > 0 with |d - (integral of c over [t0, t0 + T], 0)| <= V T: with a uniform
    current the boat's reach at T is a disc of radius V T about the drifted start, so a
    constant heading is optimal and the arrival is that scalar root (a scan, then bisection)."""
    dx, dy = goal[0] - point[0], goal[1] - point[1]

    def gap(T):
        drift = C0 / W * (np.sin(W * (t0 + T)) - math.sin(W * t0))
        return V * T - np.hypot(dx - drift, dy)
    grid = np.linspace(1e-9, 200.0, 400001)
    values = gap(grid)
    i = int(np.argmax(values >= 0))
    assert i > 0 and values[i] >= 0
    a, b = grid[i - 1], grid[i]
    for _ in range(80):
        m = 0.5 * (a + b)
        a, b = (m, b) if gap(m) < 0 else (a, m)
    return 0.5 * (a + b)


POINTS = [(-15.0, -10.0), (12.0, 8.0), (5.0, -15.0), (-10.0, 15.0)]


def node_errors(field, starts=(0.0, 5.0, 20.0)):
    """(field - exact) [s] at POINTS (nodes) on the kept slices nearest ``starts``, and the exact times."""
    errors, exact = [], []
    for t0 in starts:
        k = int(np.argmin(np.abs(field.t - t0)))
        for px, py in POINTS:
            i, j = int(np.argmin(np.abs(field.x - px))), int(np.argmin(np.abs(field.y - py)))
            ref = exact_time((field.x[i], field.y[j]), field.t[k])
            errors.append(field.values[k, j, i] - ref)
            exact.append(ref)
    return np.array(errors), np.array(exact)


@pytest.fixture(scope="module")
def reversing_fields():
    sc = reversing()
    return {h: time_to_go(sc, resolution=h, bounds=(-20.0, 20.0, -20.0, 20.0), time_span=60.0) for h in (1.0, 0.5)}


def test_a_reversing_uniform_current_matches_the_exact_arrival_time_at_first_order(reversing_fields):
    """The field at nodes on its slices against the scalar root, at two grids: within 3% of T
    on the 1 m grid (the bilinear smearing of T's cone over the steps, the module
    docstring's O(h log(1/h)) term; measured 2.1%), and the error falls by a quarter or
    more when h halves (measured 0.34 -> 0.21 -> 0.13 s at h = 1, 0.5, 0.25 m)."""
    coarse, fine = (node_errors(reversing_fields[h]) for h in (1.0, 0.5))
    assert coarse[1].min() > 5.0  # the crossings are long against the steps (the times of interest)
    assert np.all(np.abs(coarse[0]) <= 0.03 * coarse[1]), coarse
    assert np.all(coarse[0] >= -0.02)  # a DP over a finite set of headings does not beat the optimum
    assert np.max(np.abs(fine[0])) <= 0.75 * np.max(np.abs(coarse[0])), (fine[0], coarse[0])
    # the current matters: the times differ from the still-water ones by far more than the error
    still = np.array([math.hypot(px, py) / V for px, py in POINTS] * 3)
    assert np.max(np.abs(fine[1] - still)) > 5 * np.max(np.abs(fine[0]))


def test_the_interpolant_in_space_and_time_and_the_characteristic_in_time(reversing_fields):
    """at_time() between nodes and slices agrees with the exact time within the grid's error,
    has a gradient in r and t, and the characteristic path followed in time from (x, y, t0)
    arrives at the goal in T(x, y, t0) to the grid's error."""
    field = reversing_fields[0.5]
    F = field.at_time()
    for (px, py), t0 in [((-13.3, -9.1), 3.7), ((7.7, 11.2), 12.2)]:
        ref = exact_time((px, py), t0)
        value = float(F(ca.DM([px, py]), t0))
        assert abs(value - ref) <= 0.03 * ref, (value, ref)
        r, t = ca.SX.sym("r", 2), ca.SX.sym("t")
        grad = ca.Function("g", [r, t], [ca.gradient(F(r, t), ca.vertcat(r, t))])(ca.DM([px, py]), t0)
        assert np.all(np.isfinite(np.asarray(grad)))
        times, path = field.characteristic_path((px, py), t0=t0)
        assert np.allclose(path[-1], field.goal)
        assert abs(times[-1] - ref) <= 0.03 * ref, (times[-1], ref)
    with pytest.raises(ScenarioError, match="at_time"):
        field.at()


def steady_exact(X, Y, goal, c):
    """The least T with |d - c T| = V T (a uniform steady current c): the closed form."""
    dx, dy = goal[0] - X, goal[1] - Y
    a, b = V * V - (c[0] ** 2 + c[1] ** 2), dx * c[0] + dy * c[1]
    return (-b + np.sqrt(b * b + a * (dx * dx + dy * dy))) / a


def test_a_steady_current_gives_the_steady_solvers_field_at_every_time():
    """A current constant in time: the latest slice is the steady solver's field exactly.
    Where the goal is reached before the span ends (T_k(x) < t_K - t_k: the slice does not
    depend on the steady slice), in a uniform current every slice is within the grid's
    error of the closed form (1.5% of T plus a quarter of a cell's crossing; measured 0.14 s
    past 1.5%), and in a shear within the two solvers' errors of the steady solver's field;
    a steady field's at_time ignores t and equals at()."""
    xs = ys = np.linspace(-20.0, 20.0, 41)
    X, Y = np.meshgrid(xs, ys)
    goal = (3.0, 2.0)
    away = np.hypot(X - goal[0], Y - goal[1]) > 3.0  # past the seeds (each solver starts the goal its way)
    uniform = (0.4 + 0.0 * X, 0.1 + 0.0 * X)
    t, T, info = solve_unsteady(UnsteadyGrid(xs, ys, lambda s: uniform, V, goal, 0.0, 40.0))
    steady, _ = solve_zermelo(ZermeloGrid(xs, ys, *uniform, V, goal), tol=SWEEP_TOL)  # the unsteady default
    np.testing.assert_array_equal(T[-1], steady)
    assert t[0] == 0.0 and t[-1] == 40.0 and len(t) > 5
    exact = steady_exact(X, Y, goal, (0.4, 0.1))
    for k in range(len(t)):
        own = away & (exact < t[-1] - t[k] - 1.0)
        assert np.all(np.abs(T[k] - exact)[own] <= 0.015 * exact[own] + 0.25 * 1.0 / V), k
    assert (away & (exact < t[-1] - t[0] - 1.0)).sum() > 0.5 * away.sum()
    shear = (0.4 + 0.02 * X, 0.1 + 0.0 * X)
    t, T, info = solve_unsteady(UnsteadyGrid(xs, ys, lambda s: shear, V, goal, 0.0, 40.0))
    steady, _ = solve_zermelo(ZermeloGrid(xs, ys, *shear, V, goal), tol=SWEEP_TOL)
    np.testing.assert_array_equal(T[-1], steady)
    for k in range(len(t)):
        own = away & (steady < t[-1] - t[k] - 1.0)
        assert np.all(np.abs(T[k] - steady)[own] <= 0.03 * steady[own] + 1.0 / V), k
    sc = apf_ocp.Scenario(name="uniform", current=apf_ocp.Uniform(0.3, 0.1), vehicle=HeadingBoat(speed=V),
                          start=(-10.0, -5.0), goal=(0.0, 0.0), mission=apf_ocp.Mission(finish="goal"))
    field = time_to_go(sc, resolution=1.0)
    assert field.t is None
    assert float(field.at_time()([-7.3, -2.2], 123.0)) == float(field.at()([-7.3, -2.2]))


def test_the_cache_keeps_the_time_axis(tmp_path, monkeypatch):
    monkeypatch.setenv("APF_OCP_CACHE", str(tmp_path))
    first = cached_time_to_go(reversing(), resolution=2.0, unsteady=True)
    again = cached_time_to_go(reversing(), resolution=2.0, unsteady=True)
    assert "loaded_from" not in first.info and "loaded_from" in again.info
    np.testing.assert_array_equal(again.t, first.t)
    np.testing.assert_array_equal(again.values, first.values)
    assert again.values.shape == (len(first.t), len(first.y), len(first.x))
    point = ca.DM([-9.0, -4.0])
    assert float(again.at_time()(point, 7.5)) == float(first.at_time()(point, 7.5))


def test_steady_readers_refuse_a_current_that_changes_in_time():
    """The APF potential (steady) and the cache's steady readers say why; a field that is
    not in memory or on disk is simply absent for the OCP's opportunistic seed."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "tidal_reversal.toml", ["apf.attractive='time_to_go'"])
    with pytest.raises(ScenarioError, match="potential is steady") as err:
        sc.potential()
    assert err.value.key == "stream"
    assert cached_time_to_go(sc, compute=False) is None


def test_the_hybrid_on_the_unsteady_time_to_go_terminal_is_within_10_percent_of_the_ocp():
    """problems/examples/tidal_reversal.toml: the current reverses 20 s into the crossing;
    the hybrid with hybrid.terminal = "time_to_go" reads T(r, t) at the horizon's end and
    arrives (status converged: no collision, no bank) within 1.10 x the OCP's t_f."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "tidal_reversal.toml",
                               ["hybrid.terminal='time_to_go'"])
    ocp = apf_ocp.solve(sc, "ocp")
    r = apf_ocp.solve(sc, "hybrid")
    assert ocp.status == "converged" and r.status == "converged", (ocp.status, r.status, r.message)
    assert r.t_f <= 1.10 * ocp.t_f, (r.t_f, ocp.t_f)
    assert r.counters["past_field_span"] == 0  # the field covers every plan's end
    # an accepted RTI step may leave RTI_PRIMAL_TOL on the thrust row |a|^2 - a_max^2 (here 0.1 m^2/s^4),
    # which the plant clips: that is the only warning
    assert all(w.startswith("the plant limited the commanded control") for w in r.warnings), r.warnings
    assert r.counters["max_command_ratio"] <= math.sqrt(1 + RTI_PRIMAL_TOL)


def test_plans_that_end_past_the_fields_time_axis_are_counted_and_warned(monkeypatch, tmp_path):
    """Past its last time the field is read as steady at that slice: a run whose plans end there
    says so (a field spanning a fifth of a crossing, against the default three)."""
    from apf_ocp.zermelo import field
    monkeypatch.setenv("APF_OCP_CACHE", str(tmp_path))  # the short field is not the cached one
    monkeypatch.setattr(field, "SPAN_CROSSINGS", 0.2)
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "tidal_reversal.toml",
                               ["hybrid.terminal='time_to_go'", "mission.t_max=8"])
    r = apf_ocp.solve(sc, "hybrid")
    until = cached_time_to_go(sc, knowledge_scale=sc.hybrid.knowledge_scale, speed=terminal_speed(sc),
                              unsteady=True).t[-1]
    plans = [p["t"] for p in r.extra["plans"]]
    late = sum(t + sc.hybrid.horizon > until for t in plans)
    assert late > 0 and r.counters["past_field_span"] >= late
    assert any("time-to-go field's last time" in w for w in r.warnings), r.warnings
