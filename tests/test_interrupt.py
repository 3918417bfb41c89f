"""Ctrl-C (issue 22): every command, started as a user starts it (``python -m apf_ocp``),
SIGINTed mid-work, exits 130 with "interrupted" on stderr and no traceback, leaves no
temporary or half-written file, and keeps what finished marked: an interrupted run is
never a result.  Each test waits for a sign that the work is under way (a progress
line on stderr, a file) rather than a fixed long sleep.  The time from the signal to the
exit is measured and printed (``pytest -s``).  The target is 2 s (measured: 0.01-1.2 s, see
the issue's note); the shared test machine is too noisy to assert that, so the test asserts
``STOP_S`` = 5 x the target: a command that runs on after Ctrl-C (as ``reproduce`` did, for
minutes) fails, and a noisy machine does not."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MOTORBOAT = ROOT / "problems" / "thesis" / "motorboat.toml"
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"
#: a closed loop that runs far longer than any test: 250,000 steps at most
LONG_RUN = ["--set", "stream.u_max=0", "--set", "mission.t_max=2500", "--set", "apf.dt=0.01"]
HANG_S = 60.0  # after SIGINT: longer than this is a hang, not a slow exit
STOP_S = 10.0  # after SIGINT: a command stops within this, or it ran on
TEMPORARY = re.compile(r"(^\.tmp-|\.part|\.tmp$)")


class Command:
    """``python -m apf_ocp ARGS`` in ``cwd``, its stderr read line by line as it comes."""

    def __init__(self, args, cwd):
        self.proc = subprocess.Popen([sys.executable, "-m", "apf_ocp", *map(str, args)], cwd=cwd,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        self.lines, self.stdout = [], ""
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line)

    @property
    def stderr(self) -> str:
        return "".join(self.lines)

    def wait_for(self, ready, timeout=180.0):
        """Until ``ready()`` is true (the work is under way); the command must still run."""
        deadline = time.monotonic() + timeout
        while not ready():
            assert self.proc.poll() is None, f"ended ({self.proc.returncode}) before it was interrupted:\n{self.stderr}"
            assert time.monotonic() < deadline, f"not under way after {timeout} s:\n{self.stderr}"
            time.sleep(0.02)
        assert self.proc.poll() is None, f"ended before it was interrupted:\n{self.stderr}"

    def said(self, text):
        return lambda: text in self.stderr

    def interrupt(self, group=True) -> float:
        """SIGINT (to the process group, as the terminal's Ctrl-C, or to the process
        alone); waits for the exit and returns the seconds from the signal to it."""
        tic = time.monotonic()
        if group:
            os.killpg(self.proc.pid, signal.SIGINT)
        else:
            self.proc.send_signal(signal.SIGINT)
        self.stdout = self.proc.stdout.read()
        self.proc.wait(timeout=HANG_S)
        elapsed = time.monotonic() - tic
        self._reader.join(5)
        print(f"\n  SIGINT to exit: {elapsed:.2f} s", file=sys.stderr)
        assert elapsed <= STOP_S, f"{elapsed:.1f} s from SIGINT to the exit"
        return elapsed

    def check_interrupted(self):
        err = self.stderr
        assert self.proc.returncode == 130, err
        assert "interrupted" in err and "Traceback" not in err, err


def complete_files(folder: Path) -> list:
    """Every file under ``folder``, none temporary, each whole: JSON parses, every JSON
    line parses, a PNG ends in its IEND chunk, Markdown ends with a newline."""
    files = [p for p in Path(folder).rglob("*") if p.is_file()]
    for p in files:
        assert not TEMPORARY.search(p.name), f"a temporary file was left: {p}"
        data = p.read_bytes()
        if p.suffix == ".json":
            json.loads(data)
        elif p.suffix == ".jsonl":
            assert data.endswith(b"\n") or not data, p
            for line in data.splitlines():
                json.loads(line)
        elif p.suffix == ".png":
            assert data.startswith(b"\x89PNG") and data[-12:-4] == b"\x00\x00\x00\x00IEND", p
        elif p.suffix == ".md":
            assert data.endswith(b"\n"), p
    return files


def no_process_in(folder: Path) -> list:
    """The processes whose working folder is ``folder`` (a compiler left running)."""
    left = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and os.readlink(proc / "cwd") == str(folder):
                left.append((proc / "comm").read_text().strip())
        except OSError:
            continue
    return left


# ---------------------------------------------------------------- solve


@pytest.mark.parametrize("method, slow", [("apf", []), ("continuous", ["--set", "continuous.dt=0.001"]),
                                          ("hybrid", ["--set", "hybrid.step=0.01", "--set", "hybrid.dt=0.01"])])
def test_solve_of_a_closed_loop_saves_the_run_so_far_as_interrupted(tmp_path, method, slow):
    out = tmp_path / "run.json"
    cmd = Command(["solve", MOTORBOAT, "--method", method, *LONG_RUN, *slow, "--json", out], tmp_path)
    cmd.wait_for(cmd.said("... t = "))  # the closed loop's progress line: it is stepping
    cmd.interrupt()
    cmd.check_interrupted()
    complete_files(tmp_path)
    d = json.loads(out.read_text())
    assert d["status"] == "interrupted" and not d["converged"] and 0 < d["t_f"] < 2500
    assert re.search(r"interrupted at t = [0-9.]+ s", cmd.stderr)


def test_solve_ocp_stops_inside_a_long_nlp_build_and_writes_nothing(tmp_path):
    out = tmp_path / "ocp.json"
    cmd = Command(["solve", SAILBOAT, "--method", "ocp", "--set", "ocp.nodes=1000", "--json", out], tmp_path)
    cmd.wait_for(cmd.said("building the OCP NLP (1000 nodes)"))
    time.sleep(1.0)  # into the NLP's build (several seconds at 1000 nodes)
    cmd.interrupt(group=False)
    cmd.check_interrupted()
    assert not out.exists() and complete_files(tmp_path) == []


def test_an_nlp_solve_that_casadi_stopped_for_ctrl_c_raises_out_of_the_multi_start(monkeypatch):
    """CasADi's IPOPT reads Ctrl-C as a request to stop and swallows the
    KeyboardInterrupt (``NonIpopt_Exception_Thrown``): the solve must raise it, so the
    multi-start stops instead of going on to a ``converged`` exit 0."""
    from apf_ocp.model import transcription
    from apf_ocp.ocp import build_ocp, solve_problem
    from apf_ocp.scenario.scenario_file import load_scenario

    problem = build_ocp(load_scenario(SAILBOAT))
    solve_problem(problem)  # every solver built: only the solves below
    calls = []
    real = transcription.MultipleShooting.solver_for

    def swallowing(self, kind):
        solver = real(self, kind)

        def call(**args):
            calls.append(kind)
            try:  # what CasADi does with a Ctrl-C inside IPOPT: stop, and return a status
                signal.raise_signal(signal.SIGINT)
            except KeyboardInterrupt:
                pass
            return solver(**args)
        call.stats = solver.stats
        return call
    monkeypatch.setattr(transcription.MultipleShooting, "solver_for", swallowing)
    with pytest.raises(KeyboardInterrupt):
        solve_problem(problem)
    assert len(calls) == 1  # the first start was the last
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is restored


# ---------------------------------------------------------------- reproduce


def test_reproduce_stops_and_writes_no_report(tmp_path):
    out = tmp_path / "out"
    cmd = Command(["reproduce", "--quick", "--out", out], tmp_path)
    cmd.wait_for(lambda: (out / "figures" / "fig_3_3_min_time.png").exists())  # a section is done
    cmd.interrupt()
    cmd.check_interrupted()
    files = complete_files(out)
    assert not (out / "report.md").exists()  # no report presents a run cut short
    assert out / "figures" / "fig_3_3_min_time.png" in files


# ---------------------------------------------------------------- bench

BENCH = """
name = "interrupt"
repeats = 1
warmups = 0
reference = "python"
[[case]]
name = "quick"
scenario = "{motorboat}"
set = ["stream.u_max=2"]
methods = ["apf"]
variants = ["python"]
[[case]]
name = "long"
scenario = "{motorboat}"
set = {long}
methods = ["apf"]
variants = ["python"]
[variant.python]
"""


def _bench_spec(tmp_path, long_case=True):
    text = BENCH.format(motorboat=MOTORBOAT, long=json.dumps([s for s in LONG_RUN if s != "--set"]))
    if not long_case:
        text = text[:text.index('[[case]]\nname = "long"')] + "[variant.python]\n"
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path


def _bench_checks(out, records):
    complete_files(out)
    run = json.loads((out / "results.json").read_text())
    assert run["interrupted"] is True and len(run["records"]) == records
    assert all(r["status"] != "interrupted" for r in run["records"])
    report = (out / "report.md").read_text()
    assert "**Interrupted**" in report and "## quick: apf" in report and "## long" not in report


def test_bench_interrupted_mid_record_keeps_the_records_measured_and_says_so(tmp_path):
    out = tmp_path / "bench"
    cmd = Command(["bench", _bench_spec(tmp_path), "--out", out], tmp_path)
    cmd.wait_for(cmd.said("bench [2/2] long"))
    time.sleep(0.5)  # into the long run
    cmd.interrupt()
    cmd.check_interrupted()
    _bench_checks(out, records=1)  # the long record, cut short, is not one


def test_bench_interrupted_while_drawing_says_interrupted_with_a_whole_report(tmp_path):
    out = tmp_path / "bench"
    cmd = Command(["bench", _bench_spec(tmp_path, long_case=False), "--out", out], tmp_path)
    cmd.wait_for(cmd.said("drawing the figures"))
    cmd.interrupt()
    cmd.check_interrupted()
    _bench_checks(out, records=1)


# ---------------------------------------------------------------- sweep and sweep-report


def _study(tmp_path):
    """Two cases: a short one (t_max 5 s) recorded first, then one that runs for long."""
    path = tmp_path / "study.toml"
    path.write_text(f'name = "interrupt"\nscenario = "{MOTORBOAT}"\nmethods = ["apf"]\n'
                    'set = ["stream.u_max=0", "apf.dt=0.01"]\n[grid]\n"mission.t_max" = [5.0, 2500.0]\n')
    return path


def _sweep_checks(tmp_path, out):
    from apf_ocp.sweep import load_study, read_records
    from apf_ocp.sweep.engine import plan
    complete_files(out)
    records = list(read_records(out).values())
    assert all(r["status"] != "interrupted" for r in records)
    _, groups, _ = plan(load_study(_study(tmp_path)), out)
    pending = [c["params"]["mission.t_max"] for g in groups.values() for c in g]
    assert pending == [2500.0]  # a resume reruns the case cut short, and only it
    return records


def test_serial_sweep_keeps_the_finished_case_and_records_nothing_for_the_interrupted_one(tmp_path):
    out = tmp_path / "sweep"
    cmd = Command(["sweep", _study(tmp_path), "--out", out, "--executor", "serial"], tmp_path)
    results = out / "results.jsonl"
    cmd.wait_for(lambda: results.exists() and results.read_bytes().count(b"\n") == 1)  # the short case is in
    time.sleep(0.3)
    cmd.interrupt()
    cmd.check_interrupted()
    records = _sweep_checks(tmp_path, out)
    assert [r["params"]["mission.t_max"] for r in records] == [5.0]


def test_local_dask_sweep_stops_its_workers_without_a_traceback(tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "sweep"
    cmd = Command(["sweep", _study(tmp_path), "--out", out, "--workers", "1"], tmp_path)
    results = out / "results.jsonl"
    cmd.wait_for(lambda: results.exists() and results.read_bytes().count(b"\n") == 1)
    cmd.interrupt()  # the terminal's Ctrl-C: the client and its worker processes alike
    cmd.check_interrupted()
    _sweep_checks(tmp_path, out)
    time.sleep(0.5)
    left = [p for p in Path("/proc").iterdir() if p.name.isdigit() and _session(p) == cmd.proc.pid]
    assert left == [], "Dask processes outlived the sweep"


def test_a_sweep_on_a_scheduler_stops_without_a_traceback(tmp_path):
    pytest.importorskip("distributed")
    import socket
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    worker = [sys.executable, "-m", "distributed.cli.dask_worker"]
    procs = [subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        procs.append(subprocess.Popen(worker + [address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        out = tmp_path / "sweep"
        cmd = Command(["sweep", _study(tmp_path), "--out", out, "--executor", "dask", "--scheduler", address],
                      tmp_path)
        results = out / "results.jsonl"
        cmd.wait_for(lambda: results.exists() and results.read_bytes().count(b"\n") == 1)
        cmd.interrupt()
        cmd.check_interrupted()
        _sweep_checks(tmp_path, out)
    finally:
        for proc in procs:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)


def _session(proc: Path):
    try:
        return int((proc / "stat").read_text().rsplit(")", 1)[1].split()[4])
    except (OSError, IndexError, ValueError):
        return None


def test_an_interrupted_record_of_an_older_version_is_rerun_and_left_out_of_the_report(tmp_path):
    from apf_ocp.sweep import load_study, run_sweep, sweep_report
    from apf_ocp.sweep.engine import plan
    study = tmp_path / "study.toml"
    study.write_text(f'name = "old"\nscenario = "{MOTORBOAT}"\nmethods = ["apf"]\n[grid]\n"stream.u_max" = [0, 2]\n')
    out = tmp_path / "sweep"
    run_sweep(load_study(study), out, executor="serial", quiet=True)
    lines = (out / "results.jsonl").read_text().splitlines()
    old = dict(json.loads(lines[1]), status="interrupted", message="interrupted at t = 3 s")
    (out / "results.jsonl").write_text(lines[0] + "\n" + json.dumps(old) + "\n")
    _, groups, _ = plan(load_study(study), out)
    assert [c["case_id"] for g in groups.values() for c in g] == [old["case_id"]]
    summary = Path(sweep_report(out)["summary"]).read_text()
    assert "1 of 2 cases recorded" in summary and "interrupted" not in summary


def test_sweep_report_stops_with_every_file_whole_or_absent(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    ids = [f"case{i:05d}" for i in range(20000)]
    (out / "study.json").write_text(json.dumps({"name": "many", "cases": len(ids), "case_ids": ids,
                                                "grid": {"stream.u_max": [0, 1, 2, 3]}, "methods": [{"label": "apf"}]}))
    with open(out / "results.jsonl", "w") as fh:
        for i, cid in enumerate(ids):
            fh.write(json.dumps({"case_id": cid, "group": cid, "method": "apf", "params": {"stream.u_max": i % 4},
                                 "status": "converged" if i % 3 else "not_converged", "t_f": 20.0 + i % 7,
                                 "x_distance_from_goal": 0.1 + i % 5, "final_speed": 0.01 * (i % 9),
                                 "wall_s": 0.5, "error": None}) + "\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    cmd = Command(["sweep-report", out], tmp_path)
    cmd.wait_for(lambda: any(TEMPORARY.search(p.name) for p in out.iterdir()))  # a figure being written
    cmd.interrupt()
    cmd.check_interrupted()
    files = complete_files(out)
    assert {p.name: p.read_bytes() for p in files if p.name in before} == before  # the inputs untouched


# ---------------------------------------------------------------- codegen and plot


def test_codegen_build_stops_its_compilers(tmp_path):
    out = tmp_path / "c"
    cmd = Command(["codegen", MOTORBOAT, "--method", "ocp", "--out", out, "--build"], tmp_path)
    cmd.wait_for(lambda: bool(no_process_in(out)))  # the compilers run in the export's folder
    cmd.interrupt(group=False)  # this process alone: it must stop them itself
    cmd.check_interrupted()
    time.sleep(0.3)
    assert no_process_in(out) == []
    complete_files(out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert not manifest.get("build")  # no build is recorded
    assert not (out / "bin" / "closed_loop").exists()


def test_plot_stops_and_leaves_no_half_a_figure(tmp_path):
    n = 400_000
    t = [i * 0.01 for i in range(n)]
    from apf_ocp import solve
    from apf_ocp.scenario.scenario_file import load_scenario
    r = solve(load_scenario(MOTORBOAT), "apf")
    d = r.to_dict()
    d["trajectory"] = {**{k: [v * 1.0 for v in t] for k in ("t", "x", "y", "vx", "vy")}}
    d["controls"] = {"t": [0.0], "u": []}
    d["scenario_file"] = str(MOTORBOAT)
    path = tmp_path / "long.json"
    path.write_text(json.dumps(d))
    fig = tmp_path / "fig.png"
    cmd = Command(["plot", path, "--out", fig, "--histories"], tmp_path)
    cmd.wait_for(lambda: any(TEMPORARY.search(p.name) for p in tmp_path.iterdir()))  # the figure is being drawn
    cmd.interrupt()
    cmd.check_interrupted()
    assert not fig.exists()
    complete_files(tmp_path)
