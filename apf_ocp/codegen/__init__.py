"""C code generation for embedded use: export a guidance law, the RH hybrid or the
minimum-time OCP as C that builds with a C compiler and runs the closed loop on its own.

``generate(scenario, method, out_dir, settings) -> Manifest`` writes the C
(reusing an export on disk only when its hash is equal); ``build(manifest) ->
Path`` compiles it into ``out_dir/bin/closed_loop`` (the harness) and
``out_dir/lib/lib<name>.so`` (the law's Functions, which ``load`` hands back to
Python through ``casadi.external``).  Generate and build are separate steps, as
in acados.  See docs/codegen.md.

Imports ``ocp``, ``guidance`` and everything below them; ``api`` imports its C backend.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import casadi as ca

from ..version import __version__
from ..errors import ScenarioError
from ..scenario.hybrid_settings import QPSOLS
from .toolchain import build, casadi_dir, linked_libraries
from .exports import METHODS, SOLVERS, export
from .manifest import CodegenSettings, Manifest, export_hash
from .writer import write

__all__ = ["CodegenSettings", "Manifest", "generate", "build", "load", "run_harness", "linked_libraries",
           "scenario_solver", "METHODS", "SOLVERS"]


def scenario_solver(scenario, method: str) -> tuple[str, str, str | None]:
    """(solver, qpsol, note): the C export's NLP solver as the scenario sets it, for
    ``generate`` when its settings leave ``solver`` / ``qpsol`` None.  The hybrid takes
    ``hybrid.solver`` and ``hybrid.qpsol``, the OCP ``ocp.solver`` (its QP solver qrqp),
    the APF and the continuous law fatrop (they have no NLP).  IPOPT does not generate
    self-contained C: where the scenario says ipopt the export is fatrop, and ``note``
    says so (otherwise None)."""
    if method not in ("hybrid", "ocp"):
        return "fatrop", "qrqp", None
    own = scenario.hybrid if method == "hybrid" else scenario.ocp
    qpsol = scenario.hybrid.qpsol if method == "hybrid" else "qrqp"
    if own.solver in SOLVERS:
        return own.solver, qpsol, None
    return "fatrop", qpsol, (f"codegen: the scenario's {method}.solver = {own.solver} has no C export (IPOPT "
                             "does not generate self-contained C); exporting fatrop (--solver to choose)")


def _settings(settings, method: str, scenario) -> CodegenSettings:
    if settings is None:
        settings = CodegenSettings()
    if not isinstance(settings, CodegenSettings):
        raise ScenarioError(f"settings must be a CodegenSettings, not {type(settings).__name__}", "settings",
                            "<python>")
    if settings.solver is None or settings.qpsol is None:
        solver, qpsol, note = scenario_solver(scenario, method)
        if settings.solver is None and note:
            sys.stderr.write(note + "\n")
        settings = replace(settings, solver=solver if settings.solver is None else settings.solver,
                           qpsol=qpsol if settings.qpsol is None else settings.qpsol)
    name = settings.name or f"apf_ocp_{method}"
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", name):
        raise ScenarioError(f"{name!r} is not a C identifier (letters, digits, _; not starting with a digit)",
                            "--name", "<codegen>")
    if settings.solver not in SOLVERS:
        raise ScenarioError(f"unknown solver {settings.solver!r}; available: {', '.join(SOLVERS)}", "--solver",
                            "<codegen>")
    if settings.qpsol not in QPSOLS:
        raise ScenarioError(f"unknown QP solver {settings.qpsol!r}; available: {', '.join(QPSOLS)}", "--qpsol",
                            "<codegen>")
    return replace(settings, name=name)


def generate(scenario, method: str, out_dir, settings: CodegenSettings | None = None) -> Manifest:
    """Write the C export of ``method`` ("apf", "continuous", "hybrid", "ocp") on
    ``scenario`` into ``out_dir``; an export already there with the same hash is
    reused (``manifest.reused``), anything else in its files is replaced."""
    from ..scenario.scenario import Scenario
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"expected a Scenario, got {type(scenario).__name__}", "scenario", "<python>")
    if method not in METHODS:
        raise ScenarioError(f"unknown method {method!r} for code generation; available: {', '.join(METHODS)}",
                            "--method", "<codegen>")
    settings = _settings(settings, method, scenario)
    out_dir = Path(out_dir)
    digest = export_hash(scenario, method, settings)
    old = Manifest.read(out_dir)
    if old is not None and old.hash == digest and old.complete():
        old.reused = True
        return old
    tic = time.perf_counter()
    exp = export(scenario, method, settings.solver, settings.qpsol)
    v = scenario.vehicle
    meta = {"METHOD": method, "SCENARIO": scenario.name.replace('"', "'"), "HASH": digest[:16],
            "STATES": ", ".join(v.states), "CONTROLS": ", ".join(v.controls)}
    files, signatures = write(exp, settings.name, out_dir, meta, casadi_dir())
    notes = {k: v for k, v in exp.notes.items() if k != "problem"}
    manifest = Manifest(out_dir=out_dir, name=settings.name, method=method, hash=digest, scenario=scenario.name,
                        settings={"solver": settings.solver, "qpsol": settings.qpsol, "cc": settings.cc,
                                  "cflags": list(settings.cflags), "large_file_bytes": settings.large_file_bytes},
                        files=files, functions=signatures, libraries=list(exp.libraries),
                        casadi_version=ca.__version__, apf_ocp_version=__version__,
                        notes={**notes, "constants": exp.constants, "source": str(scenario.source)},
                        generate_s=time.perf_counter() - tic)
    manifest.write()
    return manifest


def load(manifest: Manifest, function: str) -> ca.Function:
    """The built law Function ``function`` (e.g. "rh_update") as a ``casadi.external``."""
    if manifest.library is None or not manifest.library.is_file():
        raise ScenarioError("the export is not built (call apf_ocp.codegen.build first)", "manifest",
                            str(manifest.out_dir))
    c_name = f"{manifest.name}_{function}"
    if c_name not in manifest.functions:
        raise ScenarioError(f"the export has no Function {function!r}; it has "
                            f"{', '.join(f[len(manifest.name) + 1:] for f in manifest.functions)}", "function",
                            str(manifest.out_dir))
    return ca.external(c_name, str(manifest.library))  # casadi.external takes the Function's name, not the file's


def run_harness(manifest: Manifest, trajectory: bool = False, repeat: int = 1, timeout: float = 600.0,
                update_times: bool = False) -> dict:
    """Run the built harness and return its JSON (a dict); ``repeat`` solves the OCP's
    plan that many times (its median time is ``plan.solve_us``); ``update_times`` adds every
    update's time (``update_us``, ``feedback_us``)."""
    if manifest.binary is None or not manifest.binary.is_file():
        raise ScenarioError("the export is not built (call apf_ocp.codegen.build first)", "manifest",
                            str(manifest.out_dir))
    cmd = [str(manifest.binary), "--repeat", str(int(repeat))] + (["--trajectory"] if trajectory else []) + (
        ["--update-times"] if update_times else [])
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"{manifest.binary} failed ({out.returncode}): {out.stderr.strip()}")
    return json.loads(out.stdout)
