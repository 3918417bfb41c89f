"""``backend = "c"``: a law's Functions generated to C, compiled once and loaded back
into Python through ``casadi.external``, so every caller of ``solve`` (the report,
the benchmarks, the sweeps) can run the generated code.

Exports live in a cache folder (``APF_OCP_CACHE``, else ``~/.cache/apf-ocp``), one
per hash: the first run generates and compiles (seconds), later ones reuse it.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..resources import cache_root
from ..errors import ScenarioError
from .toolchain import build
from .exports import SOLVERS
from .manifest import CodegenSettings, export_hash

#: the Functions each method's law takes from the export
LAW_FUNCTIONS = {"apf": ("apf_law",), "continuous": ("continuous_control",), "hybrid": ("rh_update", "apf_law")}


def cache_dir() -> Path:
    return Path(cache_root()) / "codegen"


def c_functions(scenario, method: str) -> dict:
    """{name: casadi.external} of ``method``'s law on ``scenario``, generated and built
    on first use."""
    from . import generate, load
    if method not in LAW_FUNCTIONS:
        raise ScenarioError(f'backend = "c" is for apf, continuous and hybrid, not {method}', f"{method}.backend",
                            scenario.source)
    settings = CodegenSettings()
    if method == "hybrid":
        hyb = scenario.hybrid
        if hyb.solver not in SOLVERS:
            raise ScenarioError(f'backend = "c" needs hybrid.solver = fatrop or sqpmethod (generated C), not '
                                f"{hyb.solver}", "hybrid.backend", scenario.source)
        settings = replace(settings, solver=hyb.solver, qpsol=hyb.qpsol)
    out = cache_dir() / f"{method}-{export_hash(scenario, method, settings)[:20]}"
    manifest = generate(scenario, method, out, settings)
    build(manifest)
    return {name: load(manifest, name) for name in LAW_FUNCTIONS[method]}
