"""Every bad input a new user tried gets a clean answer: exit code 2 and one line
``error: SOURCE: KEY: problem`` from the CLI (no traceback, nothing written), a
ScenarioError with source, key and problem from Python."""
from __future__ import annotations

import ast
import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys

import pytest

import apf_ocp
from apf_ocp import ExpressionField, Result, ScenarioError, load_scenario, solve
from apf_ocp.cli import commands as cli
from apf_ocp.api import METHODS, check_method
from apf_ocp.world.expressions import parse_expression

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MOTOR = os.path.join(ROOT, "problems", "thesis", "motorboat.toml")


def run_cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "apf_ocp", *args], capture_output=True, text=True,
                          timeout=timeout)


def assert_bad_input(proc, *expected):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, proc.stderr
    for text in expected:
        assert text in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ 1. output paths, before any work


@pytest.mark.parametrize("args, expected", [
    (["solve", MOTOR, "--json", "/proc/x.json"], "/proc/x.json: --json: cannot write in folder /proc"),
    (["solve", MOTOR, "--plot", "/proc/x.png"], "/proc/x.png: --plot: cannot write in folder /proc"),
    (["reproduce", "--out", "/proc/out"], "/proc/out: --out: cannot create a folder in /proc"),
    (["bench", "--json", "/proc/x.json"], "/proc/x.json: --json: cannot write in folder /proc"),
], ids=["solve-json", "solve-plot", "reproduce-out", "bench-json"])
def test_unwritable_outputs_are_rejected_before_any_work(args, expected):
    proc = run_cli(*args, timeout=60)
    assert_bad_input(proc, expected)
    assert proc.stdout == ""  # nothing ran


def test_json_and_plot_naming_one_file_is_rejected_and_the_file_kept(tmp_path):
    out = tmp_path / "same.png"
    out.write_text('{"kept": true}')
    proc = run_cli("solve", MOTOR, "--json", str(out), "--plot", str(tmp_path / "." / "same.png"))
    assert_bad_input(proc, "--plot: names the same file as --json")
    assert json.loads(out.read_text()) == {"kept": True}


def test_an_output_that_is_the_scenario_file_is_rejected(tmp_path):
    scenario = tmp_path / "m.toml"
    shutil.copy(MOTOR, scenario)
    before = scenario.read_text()
    proc = run_cli("solve", str(scenario), "--json", str(scenario))
    assert_bad_input(proc, "--json: is the scenario file")
    assert scenario.read_text() == before


def test_an_output_that_is_not_a_regular_file_is_rejected(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    assert cli.main(["solve", MOTOR, "--json", str(fifo), "--quiet"]) == cli.EXIT_BAD_INPUT
    assert cli.main(["bench", "--json", str(tmp_path), "--quick"]) == cli.EXIT_BAD_INPUT  # a directory


def test_reproduce_out_that_is_a_file_is_rejected(tmp_path, capsys):
    f = tmp_path / "report"
    f.write_text("keep")
    assert cli.main(["reproduce", "--out", str(f)]) == cli.EXIT_BAD_INPUT
    assert "exists and is not a folder" in capsys.readouterr().err and f.read_text() == "keep"


# ------------------------------------------------------------------ 2. limits and progress


def test_a_hybrid_horizon_that_cannot_finish_is_rejected_with_the_limit():
    proc = run_cli("solve", MOTOR, "--method", "hybrid", "--set", "hybrid.horizon=10000", timeout=60)
    line = assert_bad_input(proc, "hybrid.horizon:", "40000", "2000")
    assert "hybrid.dt" in line
    with pytest.raises(ScenarioError) as info:
        apf_ocp.HybridSettings(horizon=600.0, step=0.5, dt=0.25)
    assert info.value.key == "hybrid.horizon" and "limit of 2000" in info.value.problem
    assert apf_ocp.HybridSettings(horizon=500.0, step=0.5, dt=0.25).nodes == 2000  # at the limit: fine


def test_an_ocp_too_large_to_build_is_rejected_with_the_limit():
    with pytest.raises(ScenarioError) as info:
        apf_ocp.OCPSettings(nodes=1000, substeps=100)
    assert info.value.key == "ocp.substeps" and "limit of 20000" in info.value.problem
    assert apf_ocp.OCPSettings(nodes=2000, substeps=10).nodes == 2000  # at both limits: fine


@pytest.mark.parametrize("nodes", [2001, 5000])
def test_an_ocp_with_more_nodes_than_the_limit_is_bad_input_naming_it(nodes):
    """ocp.nodes = 5000 once built for minutes without a word (issue 22): beyond 2000
    nodes it is bad input with the limit named, from Python and from the command line."""
    with pytest.raises(ScenarioError) as info:
        apf_ocp.OCPSettings(nodes=nodes)
    assert info.value.key == "ocp.nodes" and "limit of 2000" in info.value.problem
    proc = run_cli("solve", MOTOR, "--method", "ocp", "--set", f"ocp.nodes={nodes}")
    assert proc.returncode == 2 and "ocp.nodes" in proc.stderr and "2000" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_progress_prints_at_most_once_a_second_with_an_eta(capsys):
    now = [0.0]
    show = cli._progress(False, clock=lambda: now[0])
    for wall, t in [(0.0, 0.0), (0.5, 1.0), (1.2, 2.0), (1.5, 3.0), (2.0, 4.0), (2.3, 5.0)]:
        now[0] = wall
        show(t, 100.0)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2, lines  # at 1.2 s and 2.3 s of wall time
    assert "t = 2.0 s of at most 100 s" in lines[0]
    assert "1 s elapsed" in lines[0] and "at most ~59 s to go" in lines[0]  # 1.2 s * 98 / 2
    assert cli._progress(True) is None


def test_ocp_build_is_announced_unless_quiet():
    proc = run_cli("solve", MOTOR, "--method", "ocp", "--set", "ocp.nodes=12", "--set", "ocp.starts=1")
    assert proc.returncode in (0, 1), proc.stderr
    assert "building the OCP NLP (12 nodes)..." in proc.stderr
    proc = run_cli("solve", MOTOR, "--method", "ocp", "--set", "ocp.nodes=12", "--set", "ocp.starts=1", "--quiet")
    assert "building" not in proc.stderr


def test_a_long_ocp_build_logs_each_nlp_unless_quiet():
    """From 300 nodes (over ~2 s of build) build_ocp logs each NLP it builds; the CLI
    shows the package's log on stderr unless --quiet."""
    sets = ["--set", "ocp.nodes=300", "--set", "ocp.starts=1"]
    proc = run_cli("solve", MOTOR, "--method", "ocp", *sets)
    assert proc.returncode in (0, 1), proc.stderr
    assert "  ... building the OCP: 300 nodes" in proc.stderr.splitlines()
    assert "building the OCP: 300" not in run_cli("solve", MOTOR, "--method", "ocp", *sets, "--quiet").stderr
    short = run_cli("solve", MOTOR, "--method", "ocp", "--set", "ocp.nodes=299", "--set", "ocp.starts=1")
    assert "  ... building" not in short.stderr


# ------------------------------------------------------------------ 3. expressions in the user's words

AST_NAMES = {name for name in dir(ast) if isinstance(getattr(ast, name), type)
             and issubclass(getattr(ast, name), ast.AST) and name[0].isupper() and len(name) > 3}
REJECTED = ["x^2", "x < y", "x.real", "np.sin(x)", "x[0]", "lambda: 1", "x if y else 1", "x and y", "not x",
            "~x", "x % 2", "x // 2", "sin(x=1)", "'text'", "True", "1j", "...", "[1, 2]", "(z := 1)", "f'{x}'",
            "sin(x)(y)", "[x for x in (1, 2)]", "", "x y", "x = 1", "10**10**10", "sin", "foo(x)", "q + 1"]


@pytest.mark.parametrize("text", REJECTED)
def test_expression_errors_use_no_syntax_tree_names(text):
    with pytest.raises(ScenarioError) as info:
        parse_expression(text, {"x": 1.0, "y": 2.0}, "stream.u")
    words = set(re.findall(r"[A-Za-z]+", info.value.problem))
    assert not words & AST_NAMES, info.value.problem
    assert info.value.key == "stream.u"


@pytest.mark.parametrize("text, expected", [
    ("x^2", "'^' is not allowed; use ** for powers"),
    ("x < 1", "comparisons are not allowed"),
    ("x.real", "attribute access is not allowed"),
    ("10**10**10", "the number overflows"),
    ("1e308*10", "the number overflows"),
    ("x // 2", "floor division"),
])
def test_expression_errors_in_words(text, expected):
    with pytest.raises(ScenarioError, match=re.escape(expected)):
        parse_expression(text, {"x": 1.0, "y": 2.0}, "stream.u")


def test_unknown_name_lists_the_functions_and_variables():
    with pytest.raises(ScenarioError) as info:
        parse_expression("z*2", {"x": 1.0, "y": 2.0}, "stream.v")
    problem = info.value.problem
    assert "unknown name 'z'" in problem and "variables: x, y" in problem
    assert "functions: abs" in problem and "sin" in problem and "atan2" in problem


def test_a_long_expression_is_shortened_in_the_message():
    text = "x + " * 30 + "q"
    with pytest.raises(ScenarioError) as info:
        parse_expression(text, {"x": 1.0, "y": 2.0}, "stream.u")
    assert repr(text[:40] + "...") in str(info.value) and text not in str(info.value)
    with pytest.raises(ScenarioError) as info:
        parse_expression("1" * 2500, {"x": 1.0}, "stream.u")
    assert len(str(info.value)) < 200 and "2000" in str(info.value)


def test_an_expression_error_from_the_cli():
    proc = run_cli("solve", MOTOR, "--set", "stream.profile=expression", "--set", "stream.u=x^2",
                   timeout=60)
    assert_bad_input(proc, "motorboat.toml: stream.u: '^' is not allowed; use ** for powers")


# ------------------------------------------------------------------ 4. methods, --version, --help


def test_method_in_the_wrong_case_gets_a_did_you_mean():
    proc = run_cli("solve", MOTOR, "--method", "OCP", timeout=60)
    assert_bad_input(proc, "--method: unknown method 'OCP'", "did you mean 'ocp'?")


def test_version_and_help():
    proc = run_cli("--version", timeout=60)
    assert proc.returncode == 0 and apf_ocp.__version__ in proc.stdout
    for args in (["--help"], ["solve", "--help"]):
        proc = run_cli(*args, timeout=60)
        assert proc.returncode == 0 and "Traceback" not in proc.stderr
        assert all(m in proc.stdout for m in METHODS), proc.stdout
    assert cli.main(["--version"]) == cli.EXIT_OK


# ------------------------------------------------------------------ 5. the Python API


@pytest.fixture(scope="module")
def motor():
    return load_scenario(MOTOR)


def test_solve_takes_settings_fields_as_keywords(motor):
    a = solve(motor, "apf", dt=0.2)
    b = solve(motor.replace(apf=dataclasses.replace(motor.apf, dt=0.2)), "apf")
    assert a.t_f == b.t_f and a.settings == b.settings and a.settings["apf"]["dt"] == 0.2
    o = solve(motor, "ocp", nodes=12, starts=1)
    p = solve(motor.replace(ocp=dataclasses.replace(motor.ocp, nodes=12)), "ocp", starts=1)
    assert o.settings == p.settings and o.settings["ocp"]["nodes"] == 12
    assert o.t_f == pytest.approx(p.t_f, rel=1e-9) and len(o.extra["starts"]) == 1
    seen = []
    solve(motor, "apf", dt=0.2, progress=lambda t, t_max: seen.append(t))
    assert seen and seen[0] < 1.0


def test_solve_rejects_a_keyword_that_is_not_a_field(motor):
    with pytest.raises(ScenarioError) as info:
        solve(motor, "ocp", nodse=60)
    assert info.value.key == "nodse" and info.value.source == "<python>"
    assert "did you mean 'nodes'?" in info.value.problem
    with pytest.raises(ScenarioError, match="setting of methods 'apf', 'continuous', 'hybrid'"):
        solve(motor, "ocp", dt=0.1)
    with pytest.raises(ScenarioError) as info:
        solve(motor, "ocp", nodes=1)
    assert info.value.key == "ocp.nodes" and info.value.source == "<python>"


def test_a_single_string_is_one_override(motor):
    sc = load_scenario(MOTOR, "stream.u_max=2")
    assert sc.current.velocity(0.0, 100.0, 0.0)[0] == pytest.approx(2.0)
    r = solve(MOTOR, "apf", overrides="apf.dt=0.2")
    assert r.settings["apf"]["dt"] == 0.2
    with pytest.raises(ScenarioError) as info:
        load_scenario(MOTOR, 5)
    assert info.value.key == "overrides"


def test_method_errors_from_python_do_not_speak_of_the_cli(motor):
    with pytest.raises(ScenarioError) as info:
        solve(motor, "Hybrid")
    assert info.value.key == "method" and "--method" not in str(info.value)
    assert "did you mean 'hybrid'?" in info.value.problem
    with pytest.raises(ScenarioError) as info:
        check_method("ocpp", key="--method", source="apf-ocp")
    assert str(info.value).startswith("apf-ocp: --method: unknown method 'ocpp'")
    with pytest.raises(ScenarioError, match="expected a method name"):
        check_method(3)


@pytest.mark.parametrize("kw, key", [({"u": "x^2"}, "stream.u"), ({"v": "sin(x"}, "stream.v"),
                                     ({"u": 1.0}, "stream.u")])
def test_expression_field_checks_its_strings_when_made(kw, key):
    with pytest.raises(ScenarioError) as info:
        ExpressionField(**kw)
    assert info.value.key == key


GOOD = {"method": "apf", "scenario": "s", "status": "converged", "t_f": 1.0,
        "final_state": {"x": 0, "y": 0, "vx": 0, "vy": 0}, "x_distance_from_goal": 0.0,
        "position_error": 0.0, "final_speed": None, "total_distance": 0.0, "compute": {"total_s": 0.1},
        "trajectory": {"t": [0.0]}, "controls": {"t": [0.0]}}


@pytest.mark.parametrize("text, key, expected", [
    ("{not json", None, "not valid JSON"),
    ("[1, 2]", None, "expected a JSON object (a result), got an array"),
    (json.dumps({"method": "apf"}), "scenario", "missing required key(s)"),
    (json.dumps({**GOOD, "t_f": "soon"}), "t_f", "expected a number, got a string"),
    (json.dumps({**GOOD, "trajectory": [1, 2]}), "trajectory", "expected an object, got an array"),
    (json.dumps({**GOOD, "status": 3}), "status", "expected a string, got a number"),
    (json.dumps({**GOOD, "compute": {"bogus": 1}}), "compute.bogus", "unknown key"),
    (json.dumps({**GOOD, "compute": {"total_s": "x"}}), "compute.total_s", "expected a number"),
    ("[" * 100000, None, "not valid JSON"),
])
def test_result_from_bad_json_is_a_scenario_error(text, key, expected):
    with pytest.raises(ScenarioError) as info:
        Result.from_json(text)
    assert info.value.source == "<json>" and info.value.key == key and expected in info.value.problem


def test_result_from_good_json_and_files(tmp_path):
    r = Result.from_json(json.dumps(GOOD))
    assert r.final_speed is None and r.compute.total_s == 0.1 and r.converged
    with pytest.raises(ScenarioError) as info:
        Result.from_dict("nope")
    assert "got a string" in info.value.problem
    bad = tmp_path / "r.json"
    bad.write_text('{"method": 1}')
    with pytest.raises(ScenarioError) as info:
        Result.load(bad)
    assert info.value.source == str(bad)
    with pytest.raises(ScenarioError, match="no such file"):
        Result.load(tmp_path / "missing.json")
    good = tmp_path / "g.json"
    r.save(good)
    assert Result.load(good).to_dict() == r.to_dict()


def test_plots_is_an_attribute_of_the_package_and_cheap_to_import():
    code = "import sys, apf_ocp; apf_ocp.plots.plot_trajectories; apf_ocp.figures.plots.plot_trajectories; print('matplotlib' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "False", proc.stderr


def test_an_infeasible_ocp_summary_says_so_before_any_metric(motor):
    r = solve(motor, "ocp", t_f_max=5.0, nodes=12, starts=1)
    assert not r.converged
    s = r.summary()
    assert s.startswith(f"ocp on {motor.name}: {r.status}: {r.message}")
    miss = r.extra["open_loop_check"]["position_error"]
    # the trajectory is the plan's controls played on the true plant: its metrics are the miss
    assert miss > 1.0 and r.position_error == pytest.approx(miss, rel=1e-6)
    assert f"position error = {miss:.3f} m" in s


def test_a_summary_leads_with_the_status_and_the_message(motor):
    r = solve(motor, "apf", dt=0.2)
    assert r.summary().startswith(f"apf on {motor.name}: {r.status}: {r.message};")


# ------------------------------------------------------------------ 6. the generic handler, Ctrl-C


def _fake_result(status, message):
    return Result(method="apf", scenario="s", status=status, t_f=3.0, final_state={"x": 1.0, "y": 2.0},
                  x_distance_from_goal=1.0, position_error=1.0, final_speed=0.5, total_distance=2.0,
                  compute=apf_ocp.Compute(), trajectory={"t": [0.0, 3.0]}, controls={"t": [0.0, 3.0]},
                  message=message)


def test_an_interrupted_run_saves_its_json_and_exits_130(tmp_path, monkeypatch, capsys):
    import apf_ocp.api
    monkeypatch.setattr(apf_ocp.api, "solve",
                        lambda *a, **k: _fake_result("interrupted", "interrupted at t = 3.0 s"))
    out = tmp_path / "r.json"
    assert cli.main(["solve", MOTOR, "--json", str(out)]) == cli.EXIT_INTERRUPTED == 130
    assert json.loads(out.read_text())["status"] == "interrupted"
    assert "interrupted at t = 3.0 s" in capsys.readouterr().err


def test_ctrl_c_exits_130_and_keeps_an_older_json(tmp_path, monkeypatch, capsys):
    import apf_ocp.api

    def interrupt(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(apf_ocp.api, "solve", interrupt)
    out = tmp_path / "r.json"
    out.write_text('{"kept": true}')
    assert cli.main(["solve", MOTOR, "--json", str(out), "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err and json.loads(out.read_text()) == {"kept": True}


def test_a_failure_inside_a_solver_is_one_line_unless_debugging(monkeypatch, capsys):
    import apf_ocp.api

    def boom(*a, **k):
        raise RuntimeError("solver exploded\nsecond line")
    monkeypatch.setattr(apf_ocp.api, "solve", boom)
    monkeypatch.delenv("APF_OCP_DEBUG", raising=False)
    assert cli.main(["solve", MOTOR, "--quiet"]) == cli.EXIT_NOT_CONVERGED
    err = capsys.readouterr().err
    assert "failed: RuntimeError: solver exploded (set APF_OCP_DEBUG=1" in err and "second line" not in err
    monkeypatch.setenv("APF_OCP_DEBUG", "1")
    with pytest.raises(RuntimeError):
        cli.main(["solve", MOTOR, "--quiet"])


def test_ctrl_c_inside_a_casadi_call_still_exits_130(monkeypatch, capsys):
    """A KeyboardInterrupt raised inside a CasADi call may reach Python as a
    SystemError ("returned a result with an exception set") caused by it."""
    import apf_ocp.api

    def wrapped(*a, **k):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("DM.__array__ returned a result with an exception set") from exc
    monkeypatch.setattr(apf_ocp.api, "solve", wrapped)
    assert cli.main(["solve", MOTOR, "--quiet"]) == cli.EXIT_INTERRUPTED
    assert "interrupted" in capsys.readouterr().err


@pytest.mark.parametrize("sets, problem", [
    (["time_to_go.resolution=-1"], "must not be negative"),
    (["time_to_go.resolution=0.05", "apf.attractive=time_to_go"], "more than time_to_go.max_cells = 100000"),
])
def test_a_bad_time_to_go_resolution_is_exit_2_naming_the_key(sets, problem):
    """time_to_go.resolution: negative at load time; a grid beyond max_cells when the
    field is computed (before any solve), both exit 2 with the key named."""
    proc = run_cli("solve", MOTOR, "--method", "apf", *[a for s in sets for a in ("--set", s)])
    assert proc.returncode == 2, proc.stderr
    assert "time_to_go.resolution" in proc.stderr and problem in proc.stderr and "Traceback" not in proc.stderr
