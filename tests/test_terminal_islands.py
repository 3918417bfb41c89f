"""The time-to-go terminal next to islands and for a boat slow to stop (issue 24, helper "failures"):
the field's spline filled into the islands, the island rows, the capture's spans and its rescue."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.guidance import capture, terminal
from apf_ocp.model.model import compile_model
from apf_ocp.world.islands import Island
from apf_ocp.zermelo.field import TimeToGo

ROOT = Path(__file__).resolve().parents[1]
ISLAND = ROOT / "problems" / "examples" / "island.toml"
STRAIT = ROOT / "problems" / "examples" / "tidal_strait.toml"
TTG = ["hybrid.terminal='time_to_go'"]


def test_the_fill_rises_into_an_island_from_the_nearest_reachable_node():
    """Reachable nodes keep their T; a blocked node gets min over the reachable nodes on the block's
    shore of T plus FILL_SLOPE times the 4-neighbour path length over V (each step 2 * 1 m / 4 m/s)."""
    xs = ys = np.arange(6.0)
    values = np.add.outer(ys, xs)  # T = x + y [s], any finite field
    values[2:4, 2:5] = np.inf
    field = TimeToGo(xs, ys, values, 4.0, (0.0, 0.0))
    filled = terminal.filled_field(field).values
    step = terminal.FILL_SLOPE * 1.0 / 4.0
    assert np.array_equal(filled[np.isfinite(values)], values[np.isfinite(values)])
    blocked = np.argwhere(~np.isfinite(values))
    shore = [(a, b) for a, b in np.argwhere(np.isfinite(values))  # reachable nodes next to the block
             if any(0 <= a + da < 6 and 0 <= b + db < 6 and not np.isfinite(values[a + da, b + db])
                    for da, db in ((1, 0), (-1, 0), (0, 1), (0, -1)))]
    for i, j in blocked:
        expected = min(values[a, b] + step * (abs(a - i) + abs(b - j)) for a, b in shore)  # a convex block
        assert filled[i, j] == pytest.approx(expected)
    whole = dataclasses.replace(field, values=np.add.outer(ys, xs))
    assert terminal.filled_field(whole) is whole


def island_row(sc, island):
    r, v = ca.SX.sym("r", 2), ca.SX.sym("v", 2)
    return ca.Function("row", [r, v], [terminal.island_stop_row(sc, island, r, v)])


def test_the_island_row_holds_where_the_boat_can_stop_or_steer_past_a_round_island():
    """Heading at a circle of radius R from a gap g to its shore grown by the margin m, at speed v: the
    boat can stop when v^2 <= 2 eta a g, or steer past when the lateral acceleration 2 (R + m - b) v^2 / s_e^2
    (b the miss distance, s_e the way to the grown disc) is at most ISLAND_DODGE a; the row is <= 0 exactly
    then, and -1 (met) along the shore or moving away."""
    sc = apf_ocp.load_scenario(ISLAND, TTG)
    island = sc.islands[0]
    row = island_row(sc, island)
    c, radius = np.asarray(island.center), island.semi_axes[0]
    eta, a, m = terminal.TIME_TO_GO_BRAKE, sc.vehicle.accel_max, sc.mission.island_margin
    rho = radius + m
    checked = {True: 0, False: 0}
    for gap in (2.0, 10.0, 30.0, 80.0):
        for speed in (1.5, 4.0, 7.0, 12.0):
            for miss in (0.0, 0.5 * rho, 0.9 * rho):
                point = c + np.array([-np.sqrt((rho + gap) ** 2 - miss ** 2), miss])
                entry = np.sqrt((rho + gap) ** 2 - miss ** 2) - np.sqrt(rho ** 2 - miss ** 2)
                normal = (point - c) / np.linalg.norm(point - c)
                approach = speed * -normal[0]  # the velocity is along +x
                reach, need = 2 * eta * a * (np.linalg.norm(point - c) - radius - m), 2 * (rho - miss) * speed ** 2 / entry ** 2
                if abs(approach ** 2 - reach) < 0.02 * reach or abs(need - terminal.ISLAND_DODGE * a) < 0.02 * a:
                    continue  # on a boundary, where the rows' smoothing decides
                can_stop, can_dodge = approach ** 2 <= reach, need <= terminal.ISLAND_DODGE * a
                value = float(row(point, [speed, 0.0]))
                assert -1.0 <= value < 1.0
                assert (value <= 0) == (can_stop or can_dodge), (gap, speed, miss, value)
                checked[value <= 0] += 1
            along = c - np.array([radius + gap, 0.0])
            assert float(row(along, [0.0, speed])) == -1.0   # along the shore: the line misses
            assert float(row(along, [-speed, 0.0])) == -1.0  # moving away
    assert min(checked.values()) >= 10  # both outcomes are exercised


@pytest.mark.parametrize("name, semi_axes, angle", [("circle", (20.0, 20.0), 0.0), ("ellipse", (30.0, 12.0), 25.0)])
def test_a_boat_the_dodge_row_lets_on_steers_past_the_island(name, semi_axes, angle):
    """Re-simulated: from random states where the row holds by its dodge alone (it cannot stop in time), a
    point mass that pushes ISLAND_DODGE a across its velocity, away from the island's centre, for the time
    the row counts on (no current, the plant's own integration at 0.01 s) stays outside the island grown
    by the margin."""
    sc = apf_ocp.load_scenario(ISLAND, TTG)
    island = Island(center=(100.0, 100.0), semi_axes=semi_axes, angle_deg=angle)
    row = island_row(sc, island)
    a, m = sc.vehicle.accel_max, sc.mission.island_margin
    A, c = island.matrix, np.asarray(island.center)
    rng = np.random.default_rng(7)
    tried = 0
    while tried < 40:
        bearing, speed = rng.uniform(0, 2 * np.pi), rng.uniform(3.0, 14.0)
        r0 = c + rng.uniform(1.5, 6.0) * max(semi_axes) * np.array([np.cos(bearing), np.sin(bearing)])
        heading = np.arctan2(*(c - r0)[::-1]) + rng.uniform(-0.4, 0.4)
        v = speed * np.array([np.cos(heading), np.sin(heading)])
        gap = island.clearance(r0) - m
        approach = -v @ ((A.T @ A @ (r0 - c)) / np.linalg.norm(A.T @ A @ (r0 - c)))
        can_stop = approach <= 0 or approach ** 2 <= 2 * terminal.TIME_TO_GO_BRAKE * a * gap
        if can_stop or float(row(r0, v)) > 0:
            continue
        tried += 1
        q, w = A @ (r0 - c), A @ v
        foot = q - (q @ w) / (w @ w) * w  # the line's nearest point to the centre, unit-circle coordinates
        side = np.linalg.solve(A, foot / np.linalg.norm(foot))
        push = terminal.ISLAND_DODGE * a * side / np.linalg.norm(side)
        r, vel = r0.copy(), v.copy()
        for _ in range(int(3 * np.linalg.norm(r0 - c) / speed / 0.01)):
            r, vel = r + 0.01 * vel + 0.5 * 0.01 ** 2 * push, vel + 0.01 * push
            assert island.level(r) > 1.0 and island.clearance(r) > 0.5 * m, (name, r0, v, r)
    assert tried == 40


def rows_of(sc):
    planner = compile_model(sc)
    xN, p = ca.SX.sym("x", 4), ca.SX.sym("p", 9)
    return terminal.terminal_constraints(sc, planner)(xN, p).shape[0]


def test_the_island_rows_and_the_capture_spans_are_for_a_boat_slow_to_stop():
    """island.toml's motorboat stops from the field's speed V = sqrt(a D) 0.75 in V/a < 6 horizons: no
    island row, the capture's spans as before; with a quarter of its thrust it takes 2x longer than 6
    horizons (V halves, a quarters): its speed row, one island row, and the capture engages and plans
    twice as long."""
    sc = apf_ocp.load_scenario(ISLAND, TTG)
    slow = apf_ocp.load_scenario(ISLAND, TTG + ["vehicle.accel_max=0.25"])
    assert terminal.stopping_time(slow) == pytest.approx(2 * terminal.stopping_time(sc))
    assert terminal.stopping_time(sc) < terminal.SLOW_STOP_HORIZONS * sc.hybrid.horizon
    assert not terminal.slow_to_stop(sc) and terminal.slow_to_stop(slow)
    # the slow boat's speed row replaces the closing and near-goal rows (2 -> 1), and it has one row per island
    assert rows_of(slow) == rows_of(sc) - 1 + len(sc.islands)
    assert capture.capture_scale(sc) == 1.0
    assert capture.capture_scale(slow) == pytest.approx(
        terminal.stopping_time(slow) / (capture.CAPTURE_STOP_HORIZONS * sc.hybrid.horizon))


def test_the_strait_with_its_current_frozen_is_crossed_round_the_islands():
    """tidal_strait.toml (a 0.4 m/s^2 motorboat, two islands on the line) with the tide frozen at its
    start: the time-to-go hybrid reaches the goal with no collision and without the APF (before: the
    NLP was infeasible from 150 m out and the APF hit the far bank)."""
    sc = apf_ocp.load_scenario(STRAIT, TTG + ["hybrid.scheme='rti'", "stream.u='1.2*y*(400 - y)/40000'"])
    r = apf_ocp.solve(sc, "hybrid")
    assert r.status == "converged", r.message
    xy = np.column_stack([r.trajectory["x"], r.trajectory["y"]])
    for island in sc.islands:
        assert np.all(island.level(xy) > 1.0)
    assert r.counters["fallback_steps"] == 0


def test_the_tidal_strait_is_crossed_near_the_optimum_without_braking_at_the_islands():
    """issue 24's must-show: tidal_strait.toml with the default hybrid converges with no collision, no APF
    step, within 1.10x the OCP's t_f (before: the island rows braked the boat to 9.4 m/s where the OCP
    passes at 12 m/s, 1.21x; without them the closing row was ridden past the point of no return)."""
    sc = apf_ocp.load_scenario(STRAIT)
    optimum = apf_ocp.solve(sc, "ocp")
    assert optimum.status == "converged", optimum.message
    r = apf_ocp.solve(sc, "hybrid", time_budget_s=30.0)  # no fallback for a slow update on a loaded machine
    assert r.status == "converged", r.message
    xy = np.column_stack([r.trajectory["x"], r.trajectory["y"]])
    for island in sc.islands:
        assert np.all(island.level(xy) > 1.0)
    assert r.counters["fallback_steps"] == 0
    assert r.t_f <= 1.10 * optimum.t_f
