"""Sweeps (issue 14): study files into cases, results.jsonl that survives kill -9, resume
without duplicates, the same values from every executor (serial, a LocalCluster, a
scheduler with two workers started by the ``dask`` CLI), errors and time limits recorded,
bad study files as exit 2, and the report's statistics."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from apf_ocp.cli.commands import main
from apf_ocp.errors import ScenarioError
from apf_ocp.sweep import clopper_pearson, load_study, read_records, run_sweep, sweep_report

ROOT = Path(__file__).resolve().parents[1]
MOTORBOAT = ROOT / "problems" / "thesis" / "motorboat.toml"
STUDIES = ROOT / "problems" / "studies"
#: what must agree between runs (compute times and the worker's name may not)
VALUES = ("status", "t_f", "x_distance_from_goal", "position_error", "final_speed", "total_distance", "message",
          "counters", "params", "method", "group", "error")


def small_study(tmp_path, extra="", u_max=(0, 1, 2, 3, 4, 5, 6, 7, 8, 9), methods='["apf", "continuous"]'):
    path = tmp_path / "study.toml"
    path.write_text(f'name = "small"\nscenario = "{MOTORBOAT}"\nmethods = {methods}\n{extra}\n'
                    f'[grid]\n"stream.u_max" = {list(u_max)}\n')
    return path


def values(folder):
    return {cid: {k: r.get(k) for k in VALUES} for cid, r in read_records(folder).items()}


def lines(folder):
    return [json.loads(x) for x in (Path(folder) / "results.jsonl").read_bytes().splitlines(keepends=True)
            if x.endswith(b"\n")]


def test_the_shipped_studies_expand_to_their_cases_with_stable_ids():
    table = load_study(STUDIES / "parametric_motorboat.toml").case_list()
    assert len(table) == 16
    assert {(c.params["stream.u_max"], c.params["apf.attractive"], c.variant.label) for c in table} == {
        (u, a, p) for u in (0, 2, 5, 10) for a in ("gaussian", "quadratic")
        for p in ("phase_1_unsaturated", "phase_2_saturated")}
    robust = load_study(STUDIES / "robustness.toml")
    cases = robust.case_list()
    assert len(cases) >= 500 and len({c.case_id for c in cases}) == len(cases)
    assert [c.case_id for c in cases] == [c.case_id for c in load_study(STUDIES / "robustness.toml").case_list()]
    quick = load_study(STUDIES / "robustness.toml", quick=True).case_list()
    assert [c.case_id for c in quick] == [c.case_id for c in cases[:len(quick)]]  # draw k does not depend on draws
    oracle = [c for c in cases if c.variant.oracle]
    assert oracle and all(c.variant.method == "ocp" for c in oracle)


def test_a_case_id_follows_the_resolved_scenario(tmp_path):
    a = load_study(small_study(tmp_path, u_max=(1,))).case_list()
    b = load_study(small_study(tmp_path, extra='set = ["vehicle.accel_max=2.0"]', u_max=(1,))).case_list()
    c = load_study(small_study(tmp_path, extra='set = ["mission.goal[0]=120.0"]', u_max=(1,))).case_list()
    assert a[0].case_id != b[0].case_id
    assert a[0].case_id == c[0].case_id  # the goal was 120 already: the same scenario, the same case


def test_serial_and_local_dask_give_the_same_records(tmp_path):
    study = load_study(small_study(tmp_path, u_max=(0, 5)))
    serial = run_sweep(study, tmp_path / "serial", executor="serial", quiet=True)
    local = run_sweep(study, tmp_path / "local", executor="local", workers=2, quiet=True)
    assert serial["recorded"] == local["recorded"] == 4 and local["workers"] == 2
    assert values(tmp_path / "serial") == values(tmp_path / "local")
    again = run_sweep(study, tmp_path / "serial", executor="serial", quiet=True)
    assert again["ran"] == 0 and again["skipped"] == 4  # finished cases are skipped


def _sweep_command(study, out, *args):
    return [sys.executable, "-m", "apf_ocp", "sweep", str(study), "--out", str(out), "--quiet", *args]


def test_kill_9_mid_run_then_resume_gives_every_case_once_as_an_uninterrupted_run(tmp_path):
    study = small_study(tmp_path)
    reference = tmp_path / "reference"
    assert main(["sweep", str(study), "--out", str(reference), "--executor", "serial", "--quiet"]) == 0
    out = tmp_path / "killed"
    proc = subprocess.Popen(_sweep_command(study, out, "--executor", "local", "--workers", "2"),
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and len(results.read_bytes().splitlines()) >= 4:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # the client, its scheduler and both workers
    proc.wait(timeout=30)
    done_before = len(read_records(out))
    assert 4 <= done_before < 20
    with open(results, "ab") as fh:  # and a crash mid-write: a torn last line
        fh.write(b'{"case_id": "torn", "status": "conv')
    subprocess.run(_sweep_command(study, out, "--executor", "local", "--workers", "2"), check=True, timeout=600)
    recorded = lines(out)
    ids = [r["case_id"] for r in recorded]
    assert len(ids) == len(set(ids)) == 20  # every case once, the torn line gone
    assert values(out) == values(reference)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_scheduler_and_two_workers_started_by_the_dask_cli_give_the_local_results(tmp_path):
    dask = Path(sys.executable).with_name("dask")
    dask_cmd = [str(dask)] if dask.exists() else [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [subprocess.Popen(dask_cmd + ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=env)]
    try:
        time.sleep(2.0)
        for _ in range(2):
            procs.append(subprocess.Popen(dask_cmd + ["worker", address, "--nworkers", "1", "--nthreads", "1",
                                                      "--no-dashboard"], stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL, start_new_session=True, env=env))
        from distributed import Client
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        study = small_study(tmp_path, u_max=(0, 3, 6))
        assert main(["sweep", str(study), "--out", str(tmp_path / "cluster"), "--executor", "dask", "--scheduler",
                     address, "--quiet"]) == 0
        assert main(["sweep", str(study), "--out", str(tmp_path / "local"), "--workers", "2", "--quiet"]) == 0
        assert len(values(tmp_path / "cluster")) == 6
        assert values(tmp_path / "cluster") == values(tmp_path / "local")
        workers = {r["worker"] for r in read_records(tmp_path / "cluster").values()}
        assert len(workers) == 2  # both workers took cases
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)


def test_errors_and_time_limits_are_recorded_and_retry_failed_reruns_them(tmp_path):
    study = small_study(tmp_path, u_max=(2,), methods='["apf", { label = "bad", method = "apf", set = '
                                                      '["apf.dt=-1.0"] }]')
    with pytest.raises(ScenarioError):  # a bad value is bad input before any work...
        load_study(study).case_list()
    study = small_study(tmp_path, u_max=(2,), methods='["apf", "hybrid"]', extra="time_limit_s = 0.05")
    s = run_sweep(load_study(study), tmp_path / "out", executor="serial", quiet=True)
    recs = {r["method"]: r for r in read_records(tmp_path / "out").values()}
    assert s["recorded"] == 2 and s["errors"] >= 1
    assert recs["hybrid"]["status"] == "time_limit" and "time limit" in recs["hybrid"]["error"]
    again = run_sweep(load_study(study), tmp_path / "out", executor="serial", quiet=True, retry_failed=True)
    assert again["ran"] == s["errors"]
    # ... and a case that raises at run time (a heading boat has no velocity state for the hybrid)
    boat = tmp_path / "boat.toml"
    boat.write_text(MOTORBOAT.read_text().replace('type = "motorboat"', 'type = "heading_boat"\nspeed = 8.0')
                    .replace("accel_max = 1.0        # [m/s^2]; the thesis's 0.1 per 0.1 s step", ""))
    raises = tmp_path / "raises.toml"
    raises.write_text(f'scenario = "{boat}"\nmethods = ["ocp", "hybrid"]\n')
    s = run_sweep(load_study(raises), tmp_path / "raises", executor="serial", quiet=True)
    recs = {r["method"]: r for r in read_records(tmp_path / "raises").values()}
    assert s["recorded"] == 2 and recs["hybrid"]["status"] == "error" and "ScenarioError" in recs["hybrid"]["error"]
    assert recs["ocp"]["error"] is None and recs["ocp"]["status"] == "converged"


@pytest.mark.parametrize("text, key", [
    ('scenario = "X"\nmethods = ["apf"]\n', "scenario"),
    ('scenario = "{m}"\nmethods = ["apff"]\n', "methods[0]"),
    ('scenario = "{m}"\nmethods = ["apf"]\nrepeat = 2\n', "repeat"),
    ('scenario = "{m}"\nmethods = ["apf"]\n[grid]\n"stream.u_max" = 3\n', "grid.stream.u_max"),
    ('scenario = "{m}"\nmethods = ["apf"]\n[random]\ndraws = 2\nkeys."stream.u_max" = {{dist = "gauss"}}\n',
     "random.keys.stream.u_max"),
    ('scenario = "{m}"\nmethods = ["apf"]\n[random]\ndraws = 2\nkeys."stream.u_max" = {{dist = "uniform", low = 3, '
     'high = 1}}\n', "random.keys.stream.u_max"),
    ('scenario = "{m}"\nmethods = ["apf"]\ntime_limit_s = -1\n', "time_limit_s"),
    ('scenario = "{m}"\nmethods = ["apf"]\nreference = "ocp"\n', "reference"),
    ('scenario = "{m}"\nmethods = ["apf"]\n[grid]\n"stream.u_max" = ["fast"]\n', "stream.u_max"),
    ('scenario = "{m}"\nmethods = [{{label = "a", method = "apf", set = ["nokey"]}}]\n', "methods[0].set"),
])
def test_bad_study_files_exit_2_naming_the_key(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text.format(m=MOTORBOAT))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--executor", "serial", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err
    assert not (out / "results.jsonl").exists()


def test_bad_sweep_options_exit_2(tmp_path, capsys):
    study = small_study(tmp_path, u_max=(1,))
    for args in (["--executor", "pool"], ["--executor", "dask"], ["--scheduler", "tcp://127.0.0.1:1"],
                 ["--workers", "0"]):
        assert main(["sweep", str(study), "--out", str(tmp_path / "o"), "--quiet", *args]) == 2
    assert main(["sweep-report", str(tmp_path / "nowhere")]) == 2
    assert "--executor" in capsys.readouterr().err


def test_clopper_pearson_matches_the_beta_quantiles():
    from scipy.stats import beta
    for k, n in ((0, 10), (3, 10), (10, 10), (47, 100), (999, 1000), (5000, 10000)):
        lo, hi = clopper_pearson(k, n)
        want_lo = 0.0 if k == 0 else beta.ppf(0.025, k, n - k + 1)
        want_hi = 1.0 if k == n else beta.ppf(0.975, k + 1, n - k)
        assert lo == pytest.approx(want_lo, abs=1e-9) and hi == pytest.approx(want_hi, abs=1e-9)


def test_the_report_counts_what_the_records_hold_and_writes_parquet(tmp_path):
    study = load_study(STUDIES / "robustness.toml", quick=True)
    out = tmp_path / "robust"
    run_sweep(study, out, executor="serial", quiet=True)
    paths = sweep_report(out)
    records = list(read_records(out).values())
    assert len(records) == 15
    for name in ("summary", "misses", "tf_ratio", "parquet", "success_stream.u_max"):
        assert os.path.getsize(paths[name]) > 1000, name
    import pyarrow.parquet as pq
    table = pq.read_table(paths["parquet"])
    assert table.num_rows == 15 and "params.stream.u_max" in table.column_names
    summary = Path(paths["summary"]).read_text()
    for method in ("apf", "continuous", "hybrid", "ocp_propagated", "ocp_optimum"):
        k = sum(r["status"] == "converged" for r in records if r["method"] == method)
        assert f"| {method} | 3 | {k / 3:.3f} |" in summary


# ------------------------------------------------------------------ review regressions


def test_a_variants_index_override_does_not_leak_into_other_cases(tmp_path):
    path = tmp_path / "leak.toml"
    path.write_text(f'scenario = "{MOTORBOAT}"\n'
                    'set = ["stream.sandbars=[{xc = 100.0, yc = 100.0, sigma_x = 30.0, sigma_y = 15.0, u_max = 2.0}]"]\n'
                    'methods = ["apf", {label = "flat", method = "apf", set = ["stream.sandbars[0].u_max=0.0"]}]\n'
                    '[grid]\n"stream.u_max" = [1.0, 2.0]\n')
    study = load_study(path)
    cases = study.case_list()
    assert study.base_set[0][1][0]["u_max"] == 2.0  # the base is untouched
    assert len({c.case_id for c in cases}) == 4
    from apf_ocp.sweep.worker import _scenario
    plain = [c for c in cases if c.variant.label == "apf"]
    assert all(_scenario(str(MOTORBOAT), c.overrides, False).current.parts[1].u_max == 2.0 for c in plain)


def test_overrides_apply_in_order_and_duplicate_cases_are_bad_input(tmp_path):
    from apf_ocp.scenario.scenario_file import apply_overrides
    data = apply_overrides({"mission": {"start": [1.0, 0.0]}},
                           [("mission.start", [80.0, 0.0]), ("mission.start[0]", 90.0), ("mission.start", [70.0, 0.0])])
    assert data["mission"]["start"] == [70.0, 0.0]
    dup = small_study(tmp_path, u_max=(0, 0.0))
    with pytest.raises(ScenarioError, match="same scenario") as err:
        load_study(dup).case_list()
    assert err.value.key == "grid"
    draws = tmp_path / "draws.toml"  # repeated draw values are distinct samples
    draws.write_text(f'scenario = "{MOTORBOAT}"\nmethods = ["apf"]\n[random]\ndraws = 6\n'
                     'keys."apf.current_knowledge" = {dist = "choice", values = ["none", "full"]}\n')
    assert len({c.case_id for c in load_study(draws).case_list()}) == 6


@pytest.mark.parametrize("extra, key", [
    ('[random]\ndraws = 2\nseed = -1\nkeys."stream.u_max" = {dist = "uniform", low = 1, high = 2}\n', "random.seed"),
    ('[random]\ndraws = 2\nkeys."stream.u_max" = {dist = "integers", low = 0.5, high = 2}\n',
     "random.keys.stream.u_max"),
    ('[random]\ndraws = 2\nkeys."stream.u_max" = {dist = "uniform", low = 1, high = 2}\n[quick]\ndraws = 0\n',
     "quick.draws"),
    ('[quick]\nrepeats = -5\n', "quick.repeats"),
])
def test_more_bad_study_values_name_their_key(tmp_path, extra, key):
    path = tmp_path / "bad.toml"
    path.write_text(f'scenario = "{MOTORBOAT}"\nmethods = ["apf"]\n{extra}')
    with pytest.raises(ScenarioError) as err:
        load_study(path, quick=True).case_list()
    assert err.value.key == key


def test_a_whole_last_record_without_its_newline_is_kept(tmp_path):
    from apf_ocp.sweep.store import Appender
    with Appender(tmp_path) as a:
        a.write({"case_id": "one", "method": "apf"})
    with open(tmp_path / "results.jsonl", "ab") as fh:
        fh.write(b'{"case_id": "two", "method": "apf"}')  # whole, no newline
    assert set(read_records(tmp_path)) == {"one", "two"}
    with Appender(tmp_path) as a:
        a.write({"case_id": "three", "method": "apf"})
    assert set(read_records(tmp_path)) == {"one", "two", "three"}


def test_non_finite_and_list_parameters_are_recorded_and_reported(tmp_path):
    path = tmp_path / "odd.toml"
    path.write_text(f'scenario = "{MOTORBOAT}"\nmethods = ["apf"]\n'
                    '[grid]\n"vehicle.accel_max" = [inf, 1.0]\n"mission.start" = [[80.0, 0.0], [90.0, 0.0]]\n')
    out = tmp_path / "odd"
    run_sweep(load_study(path), out, executor="serial", quiet=True)
    params = [r["params"]["vehicle.accel_max"] for r in read_records(out).values()]
    assert sorted(map(str, params)) == ["1.0", "1.0", "inf", "inf"]
    paths = sweep_report(out)
    text = Path(paths["summary"]).read_text()
    assert "[80.0, 0.0]" in text and "| apf | 4 |" in text


def test_the_report_of_an_empty_or_foreign_folder_is_no_traceback(tmp_path):
    (tmp_path / "results.jsonl").write_text('{"case_id": "x"}\n{"no": "id"}\n')
    paths = sweep_report(tmp_path)
    assert "0 of ? cases recorded" in Path(paths["summary"]).read_text()
    (tmp_path / "study.json").write_text("{not json")
    with pytest.raises(ScenarioError, match="study.json"):
        sweep_report(tmp_path)
