"""The real-time iteration (``hybrid.scheme = "rti"``) and the time-to-go end game in generated C:
the C closed loop takes the same RTI steps and full solves as Python, the generated HPIPM QP has
its five unset options set and allocates nothing after create (valgrind), and the time-to-go
hybrid with its capture OCP runs in pure C to the goal.  Needs a C compiler; speed is in
benchmarks/codegen_speed.py."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp import codegen
from apf_ocp.codegen.c_patches import patch_hpipm, single_definitions
from apf_ocp.codegen.exports import export
from apf_ocp.guidance.condensing import StageQP
from apf_ocp.guidance.hybrid import SoundRH
from apf_ocp.guidance.rti import HPIPM_UNSET_DEFAULTS, RealTimeIteration, qp_options

ROOT = Path(__file__).resolve().parents[1]
MOTORBOAT = ROOT / "problems" / "thesis" / "motorboat.toml"
RTI = ["hybrid.scheme='rti'", "hybrid.solver='fatrop'", "hybrid.terminal='apf'"]
TIME_TO_GO = ["hybrid.scheme='rti'", "hybrid.solver='fatrop'", "hybrid.terminal='time_to_go'"]

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def rti_export(tmp_path_factory):
    """The motorboat's RTI hybrid (APF terminal), built."""
    m = codegen.generate(apf_ocp.load_scenario(MOTORBOAT, RTI), "hybrid", tmp_path_factory.mktemp("rti"))
    codegen.build(m)
    return m


def hpipm_solve(text: str) -> str:
    start = text.index("int casadi_hpipm_solve(")
    return text[start:text.index("\n}\n", start)]


@pytest.mark.skipif(not ca.has_conic("hpipm"), reason="no HPIPM in this CasADi")
def test_the_generated_hpipm_sets_every_option_and_keeps_its_memory(tmp_path):
    """The stage-structured QP (the RTI's QP when DAQP is missing) in generated C: patched once, with
    HPIPM's five unset options and its work areas kept between solves."""
    nlp = SoundRH(apf_ocp.load_scenario(MOTORBOAT, RTI)).nlp
    rti = RealTimeIteration(nlp, np.zeros(nlp.nx), "hpipm")
    qp = StageQP(nlp, rti.order, rti.initial_rows, rti.form.j_sp, rti.form.h_sp, "hpipm",
                 qp_options("hpipm", rti.structure))
    h, a = (ca.MX.sym(n, sp) for n, sp in zip("ha", qp.mat_sp))
    vecs = [ca.MX.sym(f"v{i}", sp) for i, sp in enumerate(qp.vec_sp)]
    sol = qp.qp(h=h, a=a, g=vecs[0], lba=vecs[1], uba=vecs[2], lbx=vecs[3], ubx=vecs[4])
    cg = ca.CodeGenerator("qp.c")
    cg.add(ca.Function("qp_solve", [h, a, *vecs], [sol["x"]]))
    cg.generate(str(tmp_path) + "/")
    text = patch_hpipm((tmp_path / "qp.c").read_text())
    solve = hpipm_solve(text)
    assert "malloc(" not in solve and "free(" not in solve
    assert solve.count("apf_ocp_hpipm_buffer(") == 5
    for option, value in HPIPM_UNSET_DEFAULTS.items():
        assigned = re.findall(rf"\.hpipm_options\.{option} = ([^;]+);", text)
        assert assigned and all(float(v) == value for v in assigned), option
    assert patch_hpipm(text) == text                          # patched once only


def test_the_rti_export_solves_its_condensed_qp_with_daqp(rti_export):
    """With DAQP the RTI's QP is condensed onto the controls (guidance/condensing.py): the export links
    DAQP's static library and has no HPIPM solve."""
    text = (rti_export.out_dir / f"{rti_export.name}_law.c").read_text()
    assert "daqp" in text and "int casadi_hpipm_solve(" not in text
    assert "daqpstat" in rti_export.libraries


def test_a_repeated_fatrop_callback_is_kept_once():
    block = "void casadi_fatrop_cb_flush(void) {\n}\n"
    text = "a\n" + block + "b\n" + block + "c\n"
    assert single_definitions(text) == "a\n" + block + "b\nc\n"


def test_rti_harness_takes_the_steps_python_takes(rti_export):
    """Same Functions, same bookkeeping: every update is an RTI step or a full solve in both."""
    sc = apf_ocp.load_scenario(MOTORBOAT, RTI)
    python = apf_ocp.solve(sc, "hybrid")
    c = codegen.run_harness(rti_export)
    assert c["status"] == python.status == "converged"
    assert c["t_f"] == pytest.approx(python.t_f, abs=1e-6)
    assert c["updates"] == python.counters["updates"]
    assert c["counters"]["rti_steps"] == python.counters["rti_steps"] > 0
    assert c["counters"]["rti_fallbacks"] == python.counters["rti_fallbacks"]
    assert c["x_distance_from_goal"] <= sc.mission.goal_tol and c["final_speed"] <= sc.mission.speed_tol


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="no valgrind")
def test_the_rti_step_allocates_nothing_and_reads_nothing_uninitialised(rti_export):
    """A run of 20 s makes as many heap allocations as a run of no step at all (the QP's work areas
    are made in create's dry run), and valgrind reports no error (the unset HPIPM options)."""
    counts = {}
    for t_max in (0, 20):
        run = subprocess.run(["valgrind", str(rti_export.binary), "--t-max", str(t_max)], capture_output=True,
                             text=True, timeout=600)
        line = next(x for x in run.stderr.splitlines() if "total heap usage" in x)
        counts[t_max] = (int(line.split("usage:")[1].split("allocs")[0].replace(",", "")),
                         json.loads(run.stdout)["counters"]["rti_steps"])
        assert "ERROR SUMMARY: 0 errors" in run.stderr, run.stderr[-2000:]
    assert counts[0][1] == 0 and counts[20][1] >= 20
    assert counts[20][0] == counts[0][0], counts


def test_backend_c_runs_the_rti_update(tmp_path, monkeypatch):
    monkeypatch.setenv("APF_OCP_CACHE", str(tmp_path))
    sc = apf_ocp.load_scenario(MOTORBOAT, RTI)
    r = apf_ocp.solve(sc, "hybrid")
    c = apf_ocp.solve(sc, "hybrid", backend="c")
    assert c.status == r.status == "converged"
    assert c.t_f == pytest.approx(r.t_f, abs=1e-6)
    assert c.counters["rti_steps"] == r.counters["rti_steps"]


def test_the_time_to_go_export_has_the_end_game():
    exp = export(apf_ocp.load_scenario(MOTORBOAT, TIME_TO_GO), "hybrid", "fatrop")
    assert list(exp.law) == ["rh_update", "apf_law", "rti_prepare", "rti_feedback", "time_left", "capture_update",
                             "rh_guess", "capture_prepare", "capture_feedback"] + (
                                 ["applied_control"] if exp.constants.get("N_PREV") else [])  # hybrid.rate_limit
    assert exp.constants["CAPTURE"] == 1 and exp.constants["RTI"] == 1 and exp.constants["CAPTURE_RTI"] == 1
    outs = ["u", "dt", "applied", "w", "lam_w", "lam_g", "ok", "primal_violation", "dual_residual"]
    assert exp.law["capture_update"].name_out() == outs and exp.law["capture_feedback"].name_out() == outs


@pytest.mark.slow
def test_time_to_go_harness_captures_the_goal_as_python(tmp_path):
    """The default law in pure C: RTI updates, the capture OCP in the end game (its full solves fatrop in
    C, IPOPT in Python; RTI steps in both), within one hybrid step of Python's t_f and with the same
    RTI steps, held plans, full solves and capture updates."""
    sc = apf_ocp.load_scenario(MOTORBOAT, TIME_TO_GO + ["stream.u_max=5"])
    python = apf_ocp.solve(sc, "hybrid")
    m = codegen.generate(sc, "hybrid", tmp_path)
    codegen.build(m)
    c = codegen.run_harness(m)
    assert c["status"] == python.status == "converged"
    assert abs(c["t_f"] - python.t_f) <= sc.hybrid.step
    assert c["counters"]["capture_updates"] > 0 and c["counters"]["rti_steps"] > 0
    for key in ("updates", "rti_steps", "rti_fallbacks", "rti_held", "capture_updates", "capture_rti_steps",
                "capture_rti_fallbacks", "capture_rescues"):  # the same steps: only the full solves' solver differs
        assert c["counters"][key] == python.counters[key], key
    assert c["position_error"] <= sc.mission.goal_tol and c["final_speed"] <= sc.mission.speed_tol
