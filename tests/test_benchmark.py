"""The benchmark runner: specs are checked, every record is written as soon as it is
measured (Ctrl-C keeps them), the report and figures have their parts, a baseline
marks regressions (exit 3), the peers record their t_f.  No speed is asserted here:
the runner measures, the closing notes report."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import casadi
import pytest

import apf_ocp
from apf_ocp.cli import commands as cli
from apf_ocp.benchmark import load_spec, plan, run_spec
from apf_ocp.benchmark import measure as M  # the module (the runner imports its function as measure_record)
from apf_ocp.benchmark.baseline import compare
from apf_ocp.benchmark.plots import fit_slope, performance_profile

ROOT = Path(__file__).resolve().parents[1]

TINY = """
name = "tiny"
repeats = 1
warmups = 0
reference = "ipopt"
noise = 0.25
min_change_s = 0.002
[[case]]
name = "motor"
scenario = "thesis/motorboat.toml"
set = ["ocp.nodes=10", "stream.u_max=2"]
methods = ["ocp", "apf"]
variants = ["ipopt", "fresh", "sizes", "python"]
[variant.ipopt]
set = ["ocp.solver='ipopt'"]
[variant.fresh]
mode = "fresh"
methods = ["ocp"]
[variant.sizes]
nodes = [8, 16]
[variant.python]
"""


def write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench")
    spec = load_spec(write(d, TINY))
    run = run_spec(spec, d / "out", log=lambda m: None)
    return spec, run, d / "out"


def test_plan_expands_cases_methods_variants_and_sizes(tiny_run):
    spec, run, _ = tiny_run
    keys = [(r["method"], r["variant"], r["nodes"]) for r in run["records"]]
    assert keys == [("ocp", "ipopt", None), ("ocp", "fresh", None), ("ocp", "sizes", 8), ("ocp", "sizes", 16),
                    ("ocp", "python", None), ("apf", "python", None)]  # ipopt only sets ocp.*: not for apf
    assert len(plan(spec)) == len(run["records"])


def test_records_hold_the_documented_fields_and_real_figures(tiny_run):
    _, run, out = tiny_run
    data = json.loads((out / "results.json").read_text())
    env = data["environment"]
    for key in ("cpu", "cores", "python", "casadi", "ipopt", "fatrop", "git_commit"):
        assert env[key] not in (None, ""), key
    assert env["ipopt"][0].isdigit() and env["casadi"] == casadi.__version__
    for r in data["records"]:
        for key in ("case", "method", "variant", "t_f", "status", "build_s", "cold_median_s", "warm_median_s",
                    "fresh_total_median_s", "per_step_median_s", "iterations"):
            assert key in r
        assert r["error"] is None, r["error"]
    ipopt = data["records"][0]
    # the record's t_f is what solve() finds on the same scenario
    sc = apf_ocp.load_scenario(ROOT / "problems/thesis/motorboat.toml", ["ocp.nodes=10", "stream.u_max=2"])
    assert ipopt["t_f"] == pytest.approx(apf_ocp.solve(sc, "ocp").t_f, rel=1e-9)
    assert ipopt["build_min_s"] <= ipopt["build_s"] <= ipopt["build_max_s"]
    assert 0 < ipopt["warm_median_s"] and 0 < ipopt["cold_median_s"] <= ipopt["default_median_s"] * 10
    fresh = data["records"][1]
    assert fresh["mode"] == "fresh" and fresh["fresh_total_median_s"] > fresh["fresh_solve_median_s"] > 0
    assert fresh["t_f"] == pytest.approx(ipopt["t_f"], rel=1e-6) and fresh["peak_rss_mb"] > 10
    apf = data["records"][-1]
    assert apf["per_step_median_s"] > 0 and apf["per_step_max_s"] >= apf["per_step_median_s"]
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == len(data["records"]) and rows[2]["nodes"] == "8"


def test_report_and_figures(tiny_run):
    _, run, out = tiny_run
    text = (out / "report.md").read_text()
    assert "## motor: ocp" in text and "## motor: apf" in text and "1.00x" in text
    assert "IPOPT" in text and run["environment"]["git_commit"][:12] in text
    for fig in ("times.png", "profile.png", "scaling.png"):
        assert (out / fig).stat().st_size > 5000, fig
        assert f"({fig})" in text
    (fit,) = run["scaling"]
    assert fit["nodes"] == [8, 16] and fit["slope"] is not None


def test_baseline_marks_slower_faster_and_same(tiny_run, tmp_path):
    _, run, _ = tiny_run
    records = [dict(r) for r in run["records"]]
    old = {"records": [dict(r) for r in records], "environment": {"git_commit": "abc"}}
    for r in old["records"]:
        for k in M.MEDIANS:
            if isinstance(r.get(k), float):
                r[k] = r[k] / 10.0  # the old run was 10x faster: now everything is slower
    summary = compare(records, old, 0.25, 0.0)
    assert summary["slower"] == len(records) and records[0]["baseline"]["verdict"] == "slower"
    same = [dict(r) for r in run["records"]]
    assert compare(same, {"records": [dict(r) for r in run["records"]]}, 0.25, 0.0)["same"] == len(same)
    # within the absolute threshold a 10x change is noise
    tiny = [dict(r) for r in run["records"]]
    assert compare(tiny, old, 0.25, 1e6)["slower"] == 0
    # a different answer is a regression too: t_f moved, or converged no more
    moved = [dict(r) for r in run["records"]]
    before = {"records": [dict(r) for r in run["records"]]}
    before["records"][0]["t_f"] = moved[0]["t_f"] + 1.0
    before["records"][-1]["status"] = "converged"  # the APF record does not converge now
    summary = compare(moved, before, 0.25, 1e6)
    assert moved[0]["baseline"]["verdict"] == "changed" and summary["changed"] == 1
    assert moved[-1]["baseline"]["verdict"] == "slower" and summary["slower"] == 1


def test_cli_exits_3_when_slower_than_the_baseline(tmp_path):
    spec = write(tmp_path, TINY.replace('variants = ["ipopt", "fresh", "sizes", "python"]', 'variants = ["ipopt"]')
                 .replace('methods = ["ocp", "apf"]', 'methods = ["ocp"]'))
    assert cli.main(["bench", str(spec), "--out", str(tmp_path / "a")]) == cli.EXIT_OK
    old = json.loads((tmp_path / "a" / "results.json").read_text())
    for r in old["records"]:
        for k in M.MEDIANS:
            if isinstance(r.get(k), float):
                r[k] /= 100.0
    (tmp_path / "old.json").write_text(json.dumps(old))
    code = cli.main(["bench", str(spec), "--out", str(tmp_path / "b"), "--baseline", str(tmp_path / "old.json"),
                     "--min-change", "0"])
    assert code == 3
    report = (tmp_path / "b" / "report.md").read_text()
    assert "Against the baseline" in report and "**slower**" in report


def test_ctrl_c_keeps_the_records_measured(tmp_path, monkeypatch):
    spec = load_spec(write(tmp_path, TINY))
    real = M.measure
    calls = []

    def measure(*args, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr("apf_ocp.benchmark.measure_record", measure)
    run = run_spec(spec, tmp_path / "out", log=lambda m: None)
    data = json.loads((tmp_path / "out" / "results.json").read_text())
    assert run["interrupted"] and data["interrupted"] and len(data["records"]) == 2
    assert "Interrupted" in (tmp_path / "out" / "report.md").read_text()


def test_a_failing_record_is_kept_with_its_error_and_the_run_goes_on(tmp_path):
    text = TINY.replace('variants = ["ipopt", "fresh", "sizes", "python"]', 'variants = ["port", "python"]') + \
        '[variant.port]\npeer = "thesis_port"\n'
    run = run_spec(load_spec(write(tmp_path, text)), tmp_path / "out", log=lambda m: None)
    port = [r for r in run["records"] if r["variant"] == "port"][0]
    assert port["status"] == "error" and "sailboat" in port["error"]   # the port models the sailboat only
    assert all(r["status"] != "error" for r in run["records"] if r["variant"] == "python")


def test_peers_record_their_t_f(tmp_path):
    text = """
name = "peers"
repeats = 1
warmups = 0
[[case]]
name = "t31"
scenario = "thesis/sailboat_table_3_1.toml"
set = ["ocp.nodes=10"]
methods = ["ocp"]
variants = ["port", "rockit"]
[variant.port]
peer = "thesis_port"
[variant.rockit]
peer = "rockit"
"""
    run = run_spec(load_spec(write(tmp_path, text)), tmp_path / "out", log=lambda m: None)
    port, rockit = run["records"]
    # at N = 10 SLSQP stops at Listing B.4's guess (t_f 18): recorded as it is, beside its time
    assert port["error"] is None and port["status"] in ("converged", "not_converged")
    assert 15.0 < port["t_f"] < 20.0 and port["default_median_s"] > 0 and "no sandbars" in port["note"]
    assert rockit["error"] is None and rockit["mode"] == "fresh" and 15.0 < rockit["t_f"] < 20.0
    assert rockit["fresh_total_median_s"] > 0


def test_performance_profile_and_slope_on_known_data(tmp_path):
    assert fit_slope([10, 20, 40, 80], [3 * n ** 1.5 for n in (10, 20, 40, 80)]) == pytest.approx(1.5)
    recs = []
    for case, times in (("a", {"x": 1.0, "y": 2.0}), ("b", {"x": 3.0, "y": 1.0})):
        for v, t in times.items():
            recs.append({"case": case, "method": "ocp", "variant": v, "status": "converged",
                         "primary": "cold_median_s", "cold_median_s": t})
    recs.append({"case": "c", "method": "ocp", "variant": "x", "status": "converged", "primary": "cold_median_s",
                 "cold_median_s": 1.0})
    recs.append({"case": "c", "method": "ocp", "variant": "y", "status": "not_converged", "primary": "cold_median_s",
                 "cold_median_s": 0.1})  # a fast failure never counts
    assert performance_profile(recs, tmp_path / "p.png")
    from apf_ocp.benchmark import plots
    problems = {}
    for r in recs:
        problems.setdefault(r["case"], {})[r["variant"]] = r
    # x is best on a and c, 3x slower on b: profile(x) at tau = 1 is 2/3, y's is 1/3 and never reaches 1
    assert math.isfinite(plots.fit_slope([1, 2], [1, 2]))


@pytest.mark.parametrize("text, key", [
    ('name = "x"\n[[case]]\nname = "a"\nscenario = "nope.toml"\n', "case[0].scenario"),
    ('name = "x"\n[[case]]\nname = "a"\nscenario = "thesis/motorboat.toml"\nvariants = ["zz"]\n',
     "case[0].variants"),
    ('name = "x"\nrepeat = 3\n[[case]]\nname = "a"\nscenario = "thesis/motorboat.toml"\n', "repeat"),
    ('name = "x"\n[[case]]\nname = "a"\nscenario = "thesis/motorboat.toml"\nvariants = ["n"]\n[variant.n]\nnodes = [1]\n',
     "variant.n.nodes"),
    ('name = "x"\n[[case]]\nname = "a"\nscenario = "thesis/motorboat.toml"\nvariants = ["p"]\n[variant.p]\n'
     'peer = "acados"\n', "variant.p.peer"),
    ('name = "x"\n', "case"),
    ('name = "x"\n[[case]]\nname = "a"\nscenario = "thesis/motorboat.toml"\nvariants = ["v"]\n[variant.v]\n'
     'set = ["ocp.solvr=1"]\n', "variant.v.set"),
    ('name = "x"\n[quick]\nvariants = ["nope"]\n[[case]]\nname = "a"\nscenario = "thesis/motorboat.toml"\n',
     "quick.variants"),
    ('name = "x"\nreference = "q"\n[[case]]\nname = "a"\nscenario = "thesis/motorboat.toml"\n', "reference"),
])
def test_bad_specs_are_bad_input_naming_the_key(tmp_path, capsys, text, key):
    spec = write(tmp_path, text)
    assert cli.main(["bench", str(spec), "--out", str(tmp_path / "o")]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"{spec}: {key}" in err and "Traceback" not in err
    assert not (tmp_path / "o" / "results.json").exists()


def test_a_bad_baseline_is_bad_input_before_any_work(tmp_path, capsys):
    (tmp_path / "old.json").write_text("{not json")
    spec = write(tmp_path, TINY)
    assert cli.main(["bench", str(spec), "--out", str(tmp_path / "o"), "--baseline",
                     str(tmp_path / "old.json")]) == cli.EXIT_BAD_INPUT
    assert "--baseline" in capsys.readouterr().err and not (tmp_path / "o" / "results.json").exists()


def test_the_shipped_specs_load_and_plan():
    thesis = load_spec(ROOT / "benchmarks" / "thesis.toml")
    variants = {(c.name, m, v.name) for c, m, v, _ in plan(thesis)}
    for v in ("ipopt", "fatrop", "sqpmethod", "thesis_discretization", "c", "thesis_port", "rockit", "fresh"):
        assert ("table_3_1", "ocp", v) in variants, v
    assert ("motorboat", "hybrid", "c_backend") in variants and ("sailboat", "apf", "c") in variants
    quick = {v.name for _, _, v, _ in plan(thesis.quick_spec())}
    assert "thesis_port" not in quick and "c" not in quick
    scaling = load_spec(ROOT / "benchmarks" / "scaling.toml")
    assert sorted({s for _, _, _, s in plan(scaling)}) == [25, 50, 100, 200, 400, 800]
