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


def test_the_island_row_is_the_stopping_condition_of_a_round_island():
    """For a circle the clearance is the distance to the shore, so heading straight at it the row is
    v|v| - 2 eta a (gap - margin); along the shore it is -2 eta a (gap - margin)."""
    sc = apf_ocp.load_scenario(ISLAND, TTG)
    island = sc.islands[0]
    assert island.semi_axes[0] == island.semi_axes[1]
    c, radius = np.asarray(island.center), island.semi_axes[0]
    r, v = ca.SX.sym("r", 2), ca.SX.sym("v", 2)
    row = ca.Function("row", [r, v], [terminal.island_stop_row(sc, island, r, v)])
    eta, a, margin = terminal.TIME_TO_GO_BRAKE, sc.vehicle.accel_max, sc.mission.island_margin
    for gap, speed in ((30.0, 4.0), (10.0, 7.0), (2.0, 1.5)):
        point = c - np.array([radius + gap, 0.0])
        at = float(row(point, [speed, 0.0]))
        assert at == pytest.approx(speed * np.hypot(speed, 1e-2) - 2 * eta * a * (gap - margin), rel=1e-9)
        along = float(row(point, [0.0, speed]))
        assert along == pytest.approx(-2 * eta * a * (gap - margin), abs=1e-6)
        away = float(row(point, [-speed, 0.0]))
        assert away < along


def rows_of(sc):
    planner = compile_model(sc)
    xN, p = ca.SX.sym("x", 4), ca.SX.sym("p", 9)
    return terminal.terminal_constraints(sc, planner)(xN, p).shape[0]


def test_the_island_rows_and_the_capture_spans_are_for_a_boat_slow_to_stop():
    """island.toml's motorboat stops from the field's speed V = sqrt(a D) 0.75 in V/a < 6 horizons: no
    island row, the capture's spans as before; with a quarter of its thrust it takes 2x longer than 6
    horizons (V halves, a quarters): one island row, and the capture engages and plans twice as long."""
    sc = apf_ocp.load_scenario(ISLAND, TTG)
    slow = apf_ocp.load_scenario(ISLAND, TTG + ["vehicle.accel_max=0.25"])
    assert terminal.stopping_time(slow) == pytest.approx(2 * terminal.stopping_time(sc))
    assert terminal.stopping_time(sc) < terminal.ISLAND_STOP_HORIZONS * sc.hybrid.horizon
    assert rows_of(slow) == rows_of(sc) + len(sc.islands)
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
