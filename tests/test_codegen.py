"""C code generation: the generated harness runs the closed loop in pure C and
reproduces the Python run (the same Functions, the same end rules), the
generated solvers' failures are caught by their KKT check, exports are reused
only on an equal hash, and bad input is a clear error.  Needs a C compiler
(CI has gcc); speed is measured in benchmarks/codegen_speed.py, not here."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import apf_ocp
from apf_ocp import codegen
from apf_ocp.codegen.exports import export

ROOT = Path(__file__).resolve().parents[1]
MOTORBOAT = ROOT / "problems" / "thesis" / "motorboat.toml"
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"
ISLAND = ROOT / "problems" / "examples" / "island.toml"

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("codegen")


def harness(scenario, method, folder, **settings):
    manifest = codegen.generate(scenario, method, folder, codegen.CodegenSettings(**settings))
    codegen.build(manifest)
    return manifest, codegen.run_harness(manifest)


def assert_same_run(c, r, tol=1e-6):
    assert c["t_f"] == pytest.approx(r.t_f, abs=1e-9)
    assert c["final_state"]["x"] == pytest.approx(r.final_state["x"], abs=tol)
    assert c["final_state"]["y"] == pytest.approx(r.final_state["y"], abs=tol)
    assert c["status"] == r.status


# ------------------------------------------------------------------ closed loops in C reproduce Python


@pytest.mark.parametrize("path, sets", [
    (MOTORBOAT, []),
    (MOTORBOAT, ["apf.current_knowledge='full'", "stream.u_max=2"]),
    (SAILBOAT, []),                                                   # Listing B.2's sail solve
    (SAILBOAT, ["apf.sail_solve='delta_v'", "apf.use_drag=true"]),     # the bounded sail and drag solve
    (ISLAND, []),                                                     # ends in a collision with the island
], ids=["motorboat", "motorboat-knows-current", "sailboat", "sailboat-drag", "island"])
def test_apf_harness_reproduces_the_python_run(out, path, sets):
    sc = apf_ocp.load_scenario(path, sets)
    r = apf_ocp.solve(sc, "apf")
    _, c = harness(sc, "apf", out / f"apf-{path.stem}-{len(sets)}")
    assert_same_run(c, r)
    assert c["steps"] == r.counters["steps"]
    for key in ("saturated", "threshold_holds", "sail_solved", "sail_fallback"):
        if key in r.counters:
            assert c["counters"][key] == r.counters[key], key


def test_apf_harness_with_escape_reproduces_the_python_run(out):
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "local_minimum.toml", ["apf.escape=true"])
    r = apf_ocp.solve(sc, "apf")
    _, c = harness(sc, "apf", out / "apf-escape")
    assert r.status == "converged" and r.counters["escape_steps"] > 0
    assert_same_run(c, r)
    assert c["counters"]["escape_steps"] == r.counters["escape_steps"]
    assert c["counters"]["stalls"] == r.counters["stalls"]


@pytest.mark.parametrize("sets", [[], ["continuous.saturate=true"]], ids=["free", "saturated"])
def test_continuous_harness_reproduces_the_python_run(out, sets):
    sc = apf_ocp.load_scenario(MOTORBOAT, sets)
    r = apf_ocp.solve(sc, "continuous")
    _, c = harness(sc, "continuous", out / f"continuous-{len(sets)}")
    assert_same_run(c, r)
    assert c["counters"]["saturated"] == r.counters["saturated"]


# U_max 0 and 10 (the ends of Table 4.1's range) in CI; 2 and 5 with -m slow (25 s of C build each)
@pytest.mark.parametrize("u_max", [0, pytest.param(2, marks=pytest.mark.slow), pytest.param(5, marks=pytest.mark.slow), 10])
def test_hybrid_harness_fatrop_captures_the_goal_as_python(out, u_max):
    sc = apf_ocp.load_scenario(MOTORBOAT, [f"stream.u_max={u_max}", "hybrid.solver='fatrop'"])
    python = apf_ocp.solve(sc, "hybrid")                    # fatrop in Python: the same Functions
    ipopt = apf_ocp.solve(sc, "hybrid", solver="ipopt")     # the default solver
    _, c = harness(sc, "hybrid", out / f"hybrid-{u_max}")
    assert c["status"] == "converged" and c["ended"] == "goal"
    assert c["x_distance_from_goal"] <= 0.5 and c["final_speed"] <= 0.5
    assert abs(c["t_f"] - python.t_f) <= sc.hybrid.step
    assert abs(c["t_f"] - ipopt.t_f) <= sc.hybrid.step
    assert c["fallbacks"] == python.counters["fallback_steps"]
    assert c["updates"] == python.counters["updates"]
    assert c["update_median_us"] > 0 and c["workspace_bytes"] > 0


@pytest.mark.parametrize("qpsol", ["qrqp", "daqp"])
def test_sqpmethod_export_links_only_libc_and_libm_and_captures_the_goal(out, qpsol):
    """qrqp is generated C; daqp is linked statically from the casadi wheel (the full scheme with the
    APF terminal: the RTI's QP is HPIPM and the time-to-go capture OCP fatrop, both shared libraries)."""
    sc = apf_ocp.load_scenario(MOTORBOAT, [f"hybrid.qpsol='{qpsol}'", "hybrid.scheme='full'", "hybrid.terminal='apf'"])
    manifest, c = harness(sc, "hybrid", out / f"hybrid-sqp-{qpsol}", solver="sqpmethod", qpsol=qpsol)
    libs = codegen.linked_libraries(manifest.binary)
    allowed = ("libc.so", "libm.so", "libgcc_s.so", "ld-linux")
    assert libs and all(name.startswith(allowed) for name in libs), libs
    assert c["status"] == "converged" and c["x_distance_from_goal"] <= 0.5 and c["final_speed"] <= 0.5
    python = apf_ocp.solve(sc, "hybrid", solver="sqpmethod")
    assert c["fallbacks"] == python.counters["fallback_steps"]


def test_a_failed_generated_solve_is_caught_and_the_apf_takes_over(out):
    """An iteration cap of 1 makes every RH solve stop short; the generated solver
    still returns 0, but the KKT check inside the update says no, and the APF
    steers, in C as in Python."""
    sc = apf_ocp.load_scenario(MOTORBOAT, ["hybrid.solver='fatrop'", "hybrid.max_iter=1"])
    python = apf_ocp.solve(sc, "hybrid")
    _, c = harness(sc, "hybrid", out / "hybrid-fail")
    assert python.counters["fallback_steps"] > 0
    assert c["fallbacks"] == python.counters["fallback_steps"] == python.counters["nlp_failures"]
    assert c["counters"]["nlp_failures"] == c["fallbacks"]
    per = round(sc.hybrid.step / sc.apf.dt)  # APF steps per fallback; the run may end inside the last one
    assert (c["fallbacks"] - 1) * per < c["counters"]["fallback_steps"] <= c["fallbacks"] * per
    assert c["t_f"] == pytest.approx(python.t_f, abs=sc.hybrid.step)


def test_ocp_harness_solves_the_plan_and_replays_it(out):
    sc = apf_ocp.load_scenario(MOTORBOAT)
    manifest, c = harness(sc, "ocp", out / "ocp-motorboat")
    python = apf_ocp.solve(sc, "ocp")
    assert c["plan"]["ok"] is True
    assert c["kkt"]["primal_violation"] <= 1e-5 and c["kkt"]["dual_residual"] <= 1e-3
    assert c["t_f"] == pytest.approx(python.t_f, abs=1e-4)
    assert c["position_error"] <= sc.mission.goal_tol   # the open-loop replay on the plant reaches the goal
    assert c["replay"]["t_f"] <= c["t_f"] + 1e-9


def test_sailboat_ocp_export_stays_small(out):
    """One stage Function called per interval: the Table 3.1 OCP's C is a fraction of
    the unrolled SX transcription's 2.6-3.3 MB (the compile time is a benchmark)."""
    sc = apf_ocp.load_scenario(SAILBOAT)
    manifest = codegen.generate(sc, "ocp", out / "ocp-sailboat")
    assert manifest.files["apf_ocp_ocp_law.c"] < 1_500_000
    assert "from the relaxed optimum" in manifest.notes["ocp_nlp"]["guess"]


# ------------------------------------------------------------------ the Python backend


@pytest.mark.parametrize("method", ["apf", "continuous", "hybrid"])
def test_backend_c_gives_the_python_run(tmp_path, monkeypatch, method):
    monkeypatch.setenv("APF_OCP_CACHE", str(tmp_path))
    sc = apf_ocp.load_scenario(MOTORBOAT, ["hybrid.solver='fatrop'"])
    r = apf_ocp.solve(sc, method)
    c = apf_ocp.solve(sc, method, backend="c")
    assert c.status == r.status and c.t_f == pytest.approx(r.t_f, abs=1e-12)
    np.testing.assert_allclose(c.trajectory["x"], r.trajectory["x"], atol=1e-9)
    assert c.settings[method]["backend"] == "c"
    again = apf_ocp.solve(sc, method, backend="c")         # built once: the cache is reused
    assert again.t_f == c.t_f
    assert len(list((tmp_path / "codegen").iterdir())) == 1


def test_backend_c_needs_a_generated_solver():
    sc = apf_ocp.load_scenario(MOTORBOAT)
    with pytest.raises(apf_ocp.ScenarioError, match="hybrid.backend"):
        apf_ocp.solve(sc, "hybrid", backend="c")           # ipopt
    with pytest.raises(apf_ocp.ScenarioError, match="hybrid.backend"):
        apf_ocp.solve(sc, "hybrid", backend="fortran")


# ------------------------------------------------------------------ manifest and reuse


def test_export_is_reused_only_on_an_equal_hash(tmp_path):
    sc = apf_ocp.load_scenario(MOTORBOAT)
    first = codegen.generate(sc, "apf", tmp_path)
    assert not first.reused
    again = codegen.generate(sc, "apf", tmp_path)
    assert again.reused and again.hash == first.hash
    changed = codegen.generate(apf_ocp.load_scenario(MOTORBOAT, ["apf.gain=50"]), "apf", tmp_path)
    assert not changed.reused and changed.hash != first.hash
    data = json.loads((tmp_path / "manifest.json").read_text())
    assert data["hash"] == changed.hash and data["casadi_version"] and data["method"] == "apf"
    (tmp_path / "apf_ocp_apf_law.c").unlink()                # a file gone: generated again
    assert not codegen.generate(apf_ocp.load_scenario(MOTORBOAT, ["apf.gain=50"]), "apf", tmp_path).reused


def test_export_has_the_documented_files_and_api(tmp_path):
    sc = apf_ocp.load_scenario(MOTORBOAT)
    m = codegen.generate(sc, "hybrid", tmp_path, codegen.CodegenSettings(name="boat"))
    for f in ("boat.h", "boat.c", "boat_law.c", "boat_plant.c", "boat_config.h", "main.c", "Makefile",
              "CMakeLists.txt", "manifest.json"):
        assert (tmp_path / f).is_file(), f
    header = (tmp_path / "boat.h").read_text()
    for api in ("boat_create(void)", "boat_free(", "boat_reset(", "boat_step(boat_workspace* ws, double t",
                "boat_hold(", "BOAT_FALLBACK"):
        assert api in header
    config = (tmp_path / "boat_config.h").read_text()
    assert f"#define BOAT_NW {m.notes['rh_nlp']['nw']}" in config
    assert "#define BOAT_KKT_PRIMAL_TOL 1e-05" in config


def test_export_builds_with_make_and_cmake(tmp_path):
    if shutil.which("make") is None:
        pytest.skip("no make")
    codegen.generate(apf_ocp.load_scenario(MOTORBOAT), "apf", tmp_path)
    run = subprocess.run(["make", "-s"], cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    out = json.loads(subprocess.run([str(tmp_path / "bin" / "closed_loop")], capture_output=True,
                                    text=True).stdout)
    assert out["t_f"] == pytest.approx(apf_ocp.solve(apf_ocp.load_scenario(MOTORBOAT), "apf").t_f, abs=1e-9)
    if shutil.which("cmake") is None:
        return
    build = tmp_path / "cmake-build"
    build.mkdir()
    for cmd in (["cmake", "..", "-DCMAKE_BUILD_TYPE=Release"], ["cmake", "--build", "."]):
        run = subprocess.run(cmd, cwd=build, capture_output=True, text=True)
        assert run.returncode == 0, run.stdout + run.stderr
    again = json.loads(subprocess.run([str(build / "closed_loop")], capture_output=True, text=True).stdout)
    assert again["t_f"] == out["t_f"]


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("args, key", [
    (["--method", "hybridd"], "--method"),
    (["--method", "hybrid", "--solver", "ipopt"], "--solver"),
    (["--method", "hybrid", "--qpsol", "gurobi"], "--qpsol"),
    (["--method", "apf", "--name", "9lives"], "--name"),
    (["--method", "hybrid", "--set", "hybrid.formulation='thesis'"], "hybrid.formulation"),
    (["--method", "apf", "--set", "apf.gain=-1"], "apf.gain"),
])
def test_codegen_cli_bad_input_is_exit_2(tmp_path, args, key):
    run = subprocess.run([sys.executable, "-m", "apf_ocp", "codegen", str(MOTORBOAT), "--out", str(tmp_path / "x"),
                          *args], capture_output=True, text=True)
    assert run.returncode == 2, run.stderr
    assert key in run.stderr and "Traceback" not in run.stderr


def test_codegen_of_a_heading_boat_is_bad_input(tmp_path):
    run = subprocess.run([sys.executable, "-m", "apf_ocp", "codegen",
                          str(ROOT / "problems" / "examples" / "eddy_heading_boat.toml"), "--method", "ocp",
                          "--out", str(tmp_path)], capture_output=True, text=True)
    assert run.returncode == 2 and "vehicle.type" in run.stderr and "Traceback" not in run.stderr


def test_codegen_cli_run_prints_the_harness_json(tmp_path):
    run = subprocess.run([sys.executable, "-m", "apf_ocp", "codegen", str(MOTORBOAT), "--method", "continuous",
                          "--out", str(tmp_path), "--run"], capture_output=True, text=True)
    out = json.loads(run.stdout)
    assert run.returncode == 1 and out["status"] == "not_converged"  # continuous control misses on the motorboat
    for key in ("t_f", "final_state", "x_distance_from_goal", "final_speed", "updates", "fallbacks",
                "update_median_us", "update_max_us", "workspace_bytes"):
        assert key in out


def test_exports_only_what_a_method_needs():
    sc = apf_ocp.load_scenario(MOTORBOAT)
    assert list(export(sc, "apf").law) == ["apf_law"]
    full = ["hybrid.scheme='full'", "hybrid.terminal='apf'"]
    assert list(export(apf_ocp.load_scenario(MOTORBOAT, full + ["hybrid.rate_limit=0"]), "hybrid").law) == [
        "rh_update", "apf_law"]
    limited = export(apf_ocp.load_scenario(MOTORBOAT, full + ["hybrid.rate_limit=3"]), "hybrid")
    assert list(limited.law) == ["rh_update", "apf_law", "applied_control"]  # the rate limit's u_{-1}
    assert set(export(sc, "ocp").plant) == {"plant_step_path", "plant_step", "plant_velocity", "plant_limits"}


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="no valgrind")
@pytest.mark.parametrize("solver", ["fatrop", "sqpmethod"])
def test_the_step_allocates_nothing(tmp_path, solver):
    """A run of 20 s makes as many heap allocations as a run of no step at all: every
    allocation (ours, the generated checkout's, the solver's own) happens in create."""
    m = codegen.generate(apf_ocp.load_scenario(MOTORBOAT), "hybrid", tmp_path, codegen.CodegenSettings(solver=solver))
    codegen.build(m)
    counts = {}
    for t_max in (0, 20):
        run = subprocess.run(["valgrind", str(m.binary), "--t-max", str(t_max)], capture_output=True, text=True,
                             timeout=300)
        line = next(x for x in run.stderr.splitlines() if "total heap usage" in x)
        counts[t_max] = (int(line.split("usage:")[1].split("allocs")[0].replace(",", "")),
                         json.loads(run.stdout)["updates"])
    assert counts[0][1] == 0 and counts[20][1] >= 20
    assert counts[20][0] == counts[0][0], counts


@pytest.mark.parametrize("sets, flags, solver, says", [
    (["hybrid.solver='sqpmethod'", "hybrid.qpsol='daqp'"], [], ("sqpmethod", "daqp"), False),
    ([], [], ("fatrop", "qrqp"), True),                    # the scenario's ipopt: fatrop, said on stderr
    (["hybrid.solver='sqpmethod'"], ["--solver", "fatrop"], ("fatrop", "qrqp"), False),  # --solver overrides
])
def test_codegen_follows_the_scenarios_solver(tmp_path, sets, flags, solver, says):
    """The export's RH solver is the scenario's hybrid.solver (and qpsol), fatrop where
    it says ipopt (one stderr line), and --solver overrides it (issue 22)."""
    run = subprocess.run([sys.executable, "-m", "apf_ocp", "codegen", str(MOTORBOAT), "--method", "hybrid",
                          "--out", str(tmp_path), *flags, *[a for s in sets for a in ("--set", s)]],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert (manifest["settings"]["solver"], manifest["settings"]["qpsol"]) == solver
    assert manifest["notes"]["rh_nlp"]["solver"] == solver[0]
    assert ("hybrid.solver = ipopt has no C export" in run.stderr) == says


def test_codegen_of_the_ocp_follows_ocp_solver():
    sc = apf_ocp.load_scenario(MOTORBOAT, ["ocp.solver='sqpmethod'"])
    assert codegen.scenario_solver(sc, "ocp") == ("sqpmethod", "qrqp", None)
    solver, _, note = codegen.scenario_solver(apf_ocp.load_scenario(MOTORBOAT), "ocp")
    assert solver == "fatrop" and "ocp.solver = ipopt" in note
