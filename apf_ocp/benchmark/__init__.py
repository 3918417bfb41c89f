"""``apf-ocp bench [SPEC.toml] [--out DIR] [--baseline OLD.json] [--quick]``: the benchmark runner.

A spec (:mod:`apf_ocp.benchmark.spec`) names cases (a scenario file plus
overrides), methods and variants; every case x method x variant (x size) is one
record (:mod:`~apf_ocp.benchmark.measure`), written to ``DIR/results.json`` and
``results.csv`` as soon as it is measured, so Ctrl-C keeps them; at the end come
``report.md`` and the figures, and ``--baseline`` marks regressions (exit 3).
See docs/benchmarks.md.

Imports ``api``, ``codegen``, ``ocp`` and the layers below.
"""
from __future__ import annotations

import time
from pathlib import Path

from ..sim.results import write_text_atomic
from .baseline import compare, load_baseline
from .measure import measure as measure_record, primary_time, record_mode
from .output import SCHEMA_VERSION, environment, report, write_results
from .plots import draw_all
from .spec import BenchSpec, load_spec

__all__ = ["run_spec", "load_spec", "BenchSpec", "default_spec_path", "EXIT_SLOWER"]

#: apf-ocp bench's exit code when --baseline finds a record slower beyond the noise threshold
EXIT_SLOWER = 3


def default_spec_path(name: str = "thesis.toml") -> str:
    """``benchmarks/thesis.toml``: from the source tree, or as shipped inside the package."""
    here = Path(__file__).resolve().parents[2] / "benchmarks" / name
    if here.is_file():
        return str(here)
    from importlib import resources
    return str(resources.files("apf_ocp.benchmarks").joinpath(name))


def plan(spec: BenchSpec) -> list:
    """(case, method, variant, size) of every record, in order."""
    out = []
    for case in spec.cases:
        for method in case.methods:
            for vname in case.variants:
                v = spec.variants[vname]
                if not v.applies_to(method):
                    continue
                sizes = v.nodes if (v.nodes and method == "ocp") else v.horizons if (v.horizons and method == "hybrid") \
                    else (None,)
                out += [(case, method, v, s) for s in sizes]
    return out


def _eta(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.1f} min"


def run_spec(spec: BenchSpec, out_dir, quick: bool = False, baseline=None, noise=None, min_change_s=None,
             log=print) -> dict:
    """Measure every record of ``spec``; returns the run (the results.json content).
    ``baseline`` is a path to an earlier results.json."""
    if quick:
        spec = spec.quick_spec()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    old = load_baseline(baseline) if baseline else None
    run = {"schema": SCHEMA_VERSION,
           "spec": {"name": spec.name, "file": spec.source, "quick": quick, "repeats": spec.repeats,
                    "warmups": spec.warmups, "mode": spec.mode, "reference": spec.reference},
           "environment": environment(), "records": [], "interrupted": False}
    todo = plan(spec)
    start = time.perf_counter()
    try:
        for i, (case, method, variant, size) in enumerate(todo):
            mode = record_mode(variant, spec.mode)
            repeats = variant.repeats or spec.repeats
            label = f"{case.name} / {method} / {variant.name}" + (f" / {size:g}" if size is not None else "")
            done = time.perf_counter() - start
            eta = f", about {_eta(done / i * (len(todo) - i))} to go" if i else ""
            log(f"bench [{i + 1}/{len(todo)}] {label} ({mode}, {repeats} repeats){eta}")
            rec = measure_record(case, method, variant, size, repeats, spec.warmups, mode)
            run["records"].append(rec)
            t = primary_time(rec)
            log(f"    {rec['status']}, t_f {rec['t_f'] if rec['t_f'] is None else round(rec['t_f'], 4)}, "
                f"{rec['primary']} {'-' if t is None else f'{t:.4g} s'}" + (f"; {rec['error']}" if rec["error"] else ""))
            write_results(out_dir, run)
    except KeyboardInterrupt:
        run["interrupted"] = True
        log(f"interrupted: keeping the {len(run['records'])} records measured")
    if old is not None:
        run["baseline"] = compare(run["records"], old, spec.noise if noise is None else noise,
                                  spec.min_change_s if min_change_s is None else min_change_s, str(baseline))
    figures = []
    try:
        if not run["interrupted"]:  # interrupted: the report at once, without figures
            log(f"drawing the figures in {out_dir}")
            figures, run["scaling"] = draw_all(run["records"], out_dir)
        _write(out_dir, run, figures)
    except KeyboardInterrupt:  # Ctrl-C while drawing or writing: the files of what was measured, marked
        run["interrupted"] = True
        log(f"interrupted: keeping the {len(run['records'])} records measured")
        _write(out_dir, run, figures)
    return run


def _write(out_dir: Path, run: dict, figures: list) -> None:
    """results.json, results.csv and report.md, each atomically (whole or as before)."""
    write_results(out_dir, run)
    write_text_atomic(out_dir / "report.md", report(run, figures))
