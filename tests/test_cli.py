"""The CLI contract: result JSON keys, exit codes, and bad input exiting 2 without a traceback."""
import json
import os
import subprocess
import sys

import pytest

from apf_ocp.cli.commands import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SAIL = os.path.join(ROOT, "problems", "thesis", "sailboat_table_3_1.toml")
MOTOR = os.path.join(ROOT, "problems", "thesis", "motorboat.toml")

CONTRACT = {"method", "scenario", "status", "converged", "t_f", "final_state", "x_distance_from_goal",
            "position_error", "final_speed", "total_distance", "compute", "trajectory", "controls"}


def test_solve_apf_writes_contract_json(tmp_path):
    out = tmp_path / "out.json"
    code = main(["solve", SAIL, "--method", "apf", "--json", str(out), "--quiet"])
    data = json.loads(out.read_text())
    assert CONTRACT <= set(data)
    assert set(data["final_state"]) == {"x", "y", "vx", "vy"}
    assert {"total_s", "build_s", "solve_s", "steps", "per_step_median_s", "per_step_max_s",
            "iterations"} <= set(data["compute"])
    assert {"t", "x", "y", "vx", "vy"} <= set(data["trajectory"])
    assert {"t", "sail_angle_deg", "drag_y"} <= set(data["controls"])
    # exit code follows the status: 0 only when converged
    assert code == (0 if data["converged"] else 1)
    assert data["status"] in ("converged", "not_converged")
    assert abs(data["final_state"]["y"] - 200.0) <= 0.1 + 1e-9


def test_plot_is_written(tmp_path):
    png = tmp_path / "p.png"
    main(["solve", MOTOR, "--json", str(tmp_path / "r.json"), "--plot", str(png), "--quiet"])
    assert png.stat().st_size > 10_000


def _bad_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('name = "x"\n[stream\nwidth = 1\n')
    return str(p)


@pytest.mark.parametrize("make_args, expected", [
    (lambda t: ["solve", MOTOR, "--set", "stream.width=-5"], "stream.width: must be positive"),
    (lambda t: ["solve", _bad_toml(t)], "TOML syntax error"),
    (lambda t: ["solve", str(t / "missing.toml")], "no such file"),
    (lambda t: ["solve", MOTOR, "--set", "stream.widht=5"], "did you mean 'width'"),
    (lambda t: ["solve", MOTOR, "--set", "stream.u_max=abc"], "stream.u_max: expected a number"),
    (lambda t: ["solve", MOTOR, "--method", "bogus"], "unknown method 'bogus'"),
    (lambda t: ["solve", MOTOR, "--set", "nokey"], "expected KEY=VALUE"),
    (lambda t: ["solve", MOTOR, "--json", str(t / "no" / "dir" / "x.json")], "does not exist"),
    (lambda t: ["solve", MOTOR, "--plot", str(t / "x.txt")], "must end in .png"),
    (lambda t: ["frobnicate"], "invalid choice"),
])
def test_bad_input_exits_2_without_traceback(tmp_path, make_args, expected):
    proc = subprocess.run([sys.executable, "-m", "apf_ocp", *make_args(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "error:" in proc.stderr and expected in proc.stderr


def test_bad_input_keeps_existing_json(tmp_path):
    out = tmp_path / "keep.json"
    out.write_text('{"kept": true}')
    assert main(["solve", MOTOR, "--set", "stream.u_max=abc", "--json", str(out)]) == 2
    assert json.loads(out.read_text()) == {"kept": True}


def test_saturated_u10_misses_goal_and_exits_1(tmp_path):
    out = tmp_path / "r.json"
    code = main(["solve", MOTOR, "--set", "stream.u_max=10", "--json", str(out), "--quiet"])
    data = json.loads(out.read_text())
    assert code == 1 and data["status"] == "not_converged"
    assert data["x_distance_from_goal"] > 20.0
    assert "from the goal" in data["message"]


def test_reproduce_quick_writes_report(tmp_path):
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "## Table 3.2: Results summary for APF and OCP guidance" in text
    assert "## Table 3.1: Problem geometry" in text
    assert (tmp_path / "rep" / "figures" / "fig_3_5_apf_sailboat.png").exists()
