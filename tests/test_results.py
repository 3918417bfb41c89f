"""The Result contract: keys, internal consistency of the metrics, JSON round trip."""
from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.sim.results import STATUSES, Compute, Result

from conftest import MOTORBOAT_TOML, SAILBOAT_TOML

TOP = {"method", "scenario", "status", "converged", "t_f", "final_state", "x_distance_from_goal",
       "position_error", "final_speed", "total_distance", "compute", "trajectory", "controls"}
FINAL = {"x", "y", "vx", "vy"}
COMPUTE = {"total_s", "build_s", "solve_s", "steps", "per_step_median_s", "per_step_max_s", "iterations"}
TRAJ = {"t", "x", "y", "vx", "vy"}

CASES = {
    "motorboat": (MOTORBOAT_TOML, None),
    "motorboat_straight": (MOTORBOAT_TOML, ["stream.u_max=0", "apf.saturate=false", "vehicle.accel_max=inf"]),
    "sailboat": (SAILBOAT_TOML, None),
    "sailboat_goal_finish": (SAILBOAT_TOML, ["mission.finish='goal'", "mission.t_max=5"]),
}
_RUNS: dict = {}


def run(name):
    if name not in _RUNS:
        path, ov = CASES[name]
        sc = apf_ocp.load_scenario(path, ov)
        _RUNS[name] = (sc, apf_ocp.solve(sc))
    return _RUNS[name]


@pytest.fixture(params=sorted(CASES))
def case(request):
    return run(request.param)


def test_contract_keys(case):
    sc, r = case
    d = r.to_dict()
    assert TOP <= set(d)
    assert FINAL <= set(d["final_state"])
    assert COMPUTE <= set(d["compute"])
    assert TRAJ <= set(d["trajectory"])
    assert "t" in d["controls"]
    assert set(d["controls"]) - {"t"} == {name for name, _, _ in sc.vehicle.control_report}
    assert d["method"] == "apf" and d["scenario"] == sc.name
    assert d["status"] in STATUSES
    assert d["converged"] is (d["status"] == "converged")


def test_array_lengths(case):
    sc, r = case
    n = len(r.trajectory["t"])
    for key, values in r.trajectory.items():
        assert len(values) == n, key
    m = len(r.controls["t"])
    assert m == n                      # the control grid has the trajectory's nodes
    for key, values in r.controls.items():
        if key != "t":
            assert len(values) == m - 1, key
    assert np.all(np.diff(r.controls["t"]) > 0)
    assert r.controls["t"][0] == 0.0 and r.controls["t"][-1] == pytest.approx(r.t_f, abs=1e-12)


def test_metrics_are_consistent_with_the_trajectory(case):
    sc, r = case
    tr = r.trajectory
    x, y = np.asarray(tr["x"]), np.asarray(tr["y"])
    gx, gy = sc.goal
    assert r.t_f == tr["t"][-1]
    assert (r.final_state["x"], r.final_state["y"]) == (x[-1], y[-1])
    assert (r.final_state["vx"], r.final_state["vy"]) == (tr["vx"][-1], tr["vy"][-1])
    assert r.x_distance_from_goal == pytest.approx(abs(x[-1] - gx), abs=1e-12)
    assert r.position_error == pytest.approx(math.hypot(x[-1] - gx, y[-1] - gy), abs=1e-12)
    assert r.total_distance == pytest.approx(float(np.sum(np.hypot(np.diff(x), np.diff(y)))), rel=1e-12)
    gvx, gvy = sc.mission.goal_velocity
    assert r.final_speed == pytest.approx(math.hypot(tr["vx"][-1] - gvx, tr["vy"][-1] - gvy), rel=1e-12)
    ok = r.position_error <= sc.mission.goal_tol and r.final_speed <= sc.mission.speed_tol
    assert r.converged == ok


def test_trajectory_velocity_is_ground_velocity(case):
    sc, r = case
    model = apf_ocp.compile_model(sc)
    tr = r.trajectory
    for k in range(0, len(tr["t"]), 7):
        c = np.asarray(model.current(ca.DM([tr["x"][k], tr["y"][k]]), 0.0)).ravel()
        assert tr["vx"][k] == pytest.approx(c[0] + tr["vx_water"][k], abs=1e-9)
        assert tr["vy"][k] == pytest.approx(c[1] + tr["vy_water"][k], abs=1e-9)


def test_compute_block(case):
    sc, r = case
    c = r.compute
    assert isinstance(c, Compute)
    assert c.build_s >= 0 and c.solve_s >= 0
    assert c.total_s == pytest.approx(c.build_s + c.solve_s, rel=1e-12)
    assert c.steps == len(r.controls["t"]) - 1
    assert 0 <= c.per_step_median_s <= c.per_step_max_s
    assert isinstance(c.iterations, int) and c.iterations >= 0


def test_json_round_trip(case):
    sc, r = case
    text = r.to_json()
    json.loads(text)      # strict JSON (no NaN)
    again = Result.from_json(text)
    assert again.to_dict() == r.to_dict()
    assert again.compute == r.compute
    assert again.converged == r.converged


def test_save_and_reload(tmp_path):
    sc, r = run("sailboat")
    path = tmp_path / "sub" / "result.json"
    r.save(path)
    assert Result.from_json(path.read_text()).to_dict() == r.to_dict()
    r.save(path)     # overwrite in place
    assert [p.name for p in path.parent.iterdir()] == ["result.json"]


def test_extra_keys_survive_the_round_trip():
    sc, r = run("motorboat")
    d = r.to_dict()
    assert "commanded_positions" in d
    assert len(d["commanded_positions"]["x"]) == len(r.controls["t"]) - 1
    assert Result.from_dict(d).to_dict()["commanded_positions"] == d["commanded_positions"]


def test_non_finite_values_become_null():
    r = Result(method="apf", scenario="s", status="failed", t_f=float("nan"),
               final_state={"x": float("inf"), "y": 0.0, "vx": np.float64(1.5), "vy": -float("inf")},
               x_distance_from_goal=float("nan"), position_error=1.0, final_speed=np.float64(2.0),
               total_distance=0.0, compute=Compute(), trajectory={"t": np.array([0.0, 1.0])},
               controls={"t": [0.0, 1.0], "accel_x": [float("nan")]})
    d = json.loads(r.to_json())
    assert d["t_f"] is None and d["final_state"]["x"] is None and d["final_state"]["vy"] is None
    assert d["final_state"]["vx"] == 1.5 and d["final_speed"] == 2.0
    assert d["trajectory"]["t"] == [0.0, 1.0] and d["controls"]["accel_x"] == [None]
    assert d["converged"] is False


def test_summary_mentions_the_metrics():
    sc, r = run("motorboat")
    s = r.summary()
    assert r.status in s and f"{r.t_f:.3f}" in s and f"{r.total_distance:.2f}" in s
