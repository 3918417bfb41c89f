"""A benchmark run's files: results.json (environment + records), results.csv, report.md.

results.json schema (``SCHEMA_VERSION``):

- ``spec``: the spec's name and file, ``quick``, ``repeats``, ``warmups``, ``mode``, ``reference``;
- ``environment``: ``cpu`` (model), ``cores``, ``python``, ``casadi``, ``ipopt``, ``fatrop``,
  ``platform``, ``git_commit`` (with ``git_dirty``), ``apf_ocp``, ``started``;
- ``records``: one per case x method x variant (x size), the fields of
  ``apf_ocp.benchmark.measure.FIELDS`` (times in seconds, medians with min and max;
  null when not measured), plus ``baseline`` verdicts when compared;
- ``interrupted``: true when Ctrl-C stopped the run (the records measured so far are kept).
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca

from ..sim.results import write_text_atomic
from ..version import __version__
from .measure import FIELDS, primary_time

SCHEMA_VERSION = 1


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "cpu model")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _library_version(stem: str) -> str:
    """A solver library's version from its file name in the casadi wheel (libipopt.so.3.14.19)."""
    folder = os.path.dirname(ca.__file__)
    names = [f[len(stem) + 4:] for f in os.listdir(folder) if f.startswith(f"{stem}.so.")]
    names = sorted(names, key=lambda v: [int(p) if p.isdigit() else 0 for p in v.split(".")])
    return names[-1] if names else "unknown"


def _version(package: str) -> str:
    from importlib import metadata
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def _cc_version() -> str:
    try:
        out = subprocess.run(["cc", "--version"], capture_output=True, text=True, timeout=10).stdout
        return out.splitlines()[0] if out else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "not found"


def _git() -> tuple[str, bool]:
    here = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
        return commit or "unknown", dirty
    except (OSError, subprocess.SubprocessError):
        return "unknown", False


def environment() -> dict:
    commit, dirty = _git()
    return {"cpu": _cpu_model(), "cores": os.cpu_count(), "python": sys.version.split()[0],
            "numpy": _version("numpy"), "scipy": _version("scipy"), "rockit": _version("rockit-meco"),
            "cc": _cc_version(),
            "casadi": ca.__version__, "ipopt": _library_version("libipopt"), "fatrop": _library_version("libfatrop"),
            "platform": platform.platform(), "git_commit": commit, "git_dirty": dirty, "apf_ocp": __version__,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def _clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def clean_run(run: dict) -> dict:
    """The run with non-finite numbers as null (valid JSON)."""
    return {**run, "records": [{k: _clean(v) for k, v in r.items()} for r in run["records"]]}


def write_results(out_dir: Path, run: dict) -> None:
    """results.json and results.csv, atomically (called after every record)."""
    run = clean_run(run)
    records = run["records"]
    write_text_atomic(out_dir / "results.json", json.dumps(run, indent=1) + "\n")
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(FIELDS) + ["baseline"], extrasaction="ignore")
    w.writeheader()
    for r in records:
        row = dict(r)
        if isinstance(row.get("baseline"), dict):
            row["baseline"] = row["baseline"].get("verdict", "")
        w.writerow(row)
    write_text_atomic(out_dir / "results.csv", buf.getvalue())


def _ms(value) -> str:
    if value is None:
        return ""
    if value < 1e-3:
        return f"{value * 1e6:.1f} us"
    if value < 1.0:
        return f"{value * 1e3:.1f} ms"
    return f"{value:.2f} s"


def _label(r: dict) -> str:
    size = r.get("nodes") or r.get("horizon")
    return r["variant"] + (f" ({'N' if r.get('nodes') else 'h'} = {size:g})" if size else "")


def report(run: dict, figures: list) -> str:
    """report.md: the environment, then per case x method a table of every variant with
    its ratio against the reference variant (no ratio column values without one)."""
    env, spec = run["environment"], run["spec"]
    lines = [f"# Benchmark: {spec['name']}", "",
             f"{env['cpu']}, {env['cores']} cores; Python {env['python']}, CasADi {env['casadi']}, IPOPT "
             f"{env['ipopt']}, fatrop {env['fatrop']}; apf-ocp {env['apf_ocp']} at {env['git_commit'][:12]}"
             f"{' (uncommitted changes)' if env.get('git_dirty') else ''}; {env['started']}.", "",
             f"Medians over {spec['repeats']} repeat{'s' if spec['repeats'] != 1 else ''} (a variant may set its own; "
             f"min-max in results.json), {spec['warmups']} untimed warm-up(s), "
             f"builds apart{'; --quick' if spec.get('quick') else ''}."
             + (" **Interrupted**: the records measured before Ctrl-C." if run.get("interrupted") else ""), ""]
    groups = {}
    for r in run["records"]:
        groups.setdefault((r["case"], r["method"]), []).append(r)
    for (case, method), rows in groups.items():
        ref = [r for r in rows if r["variant"] == spec.get("reference") and not r.get("nodes") and not r.get("horizon")]
        ref_t = primary_time(ref[0]) if ref else None
        lines += [f"## {case}: {method}", ""]
        head = ["variant", "mode", "status", "t_f [s]", "build", "cold", "default", "warm", "fresh total",
                "per step", "iterations", "ratio"]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        for r in rows:
            t = primary_time(r)
            ratio = f"{t / ref_t:.2f}x" if t and ref_t else ""
            cells = [_label(r), r.get("mode") or "", r.get("status") or "",
                     "" if r.get("t_f") is None else f"{r['t_f']:.4f}", _ms(r.get("build_s")),
                     _ms(r.get("cold_median_s")), _ms(r.get("default_median_s")), _ms(r.get("warm_median_s")),
                     _ms(r.get("fresh_total_median_s")), _ms(r.get("per_step_median_s")),
                     "" if r.get("iterations") is None else str(r["iterations"]), ratio]
            lines.append("| " + " | ".join(cells) + " |")
        notes = [f"- {_label(r)}: {r['error'] or r['note']}" for r in rows if r.get("error") or r.get("note")]
        lines += [""] + notes + [""]
        if ref_t:
            lines += [f"Ratio: each variant's headline time over {spec['reference']}'s (below 1 is faster). The "
                      "headline is the default solve for the OCP in process, one whole run for a closed loop, the "
                      "fresh total in a fresh process, the solve (OCP) or the step (laws) in generated C.", ""]
    if run.get("baseline"):
        b = run["baseline"]
        lines += ["## Against the baseline", "",
                  f"{b['file']} ({b['commit'][:12]}): {b['slower']} slower, {b['changed']} changed, {b['faster']} "
                  f"faster, {b['same']} the "
                  f"same, {b['missing']} not in the baseline; threshold: {b['noise']:.0%} and {b['min_change_s'] * 1e3:.1f} ms.",
                  ""]
        for r in run["records"]:
            v = r.get("baseline")
            if isinstance(v, dict) and v.get("verdict") in ("slower", "changed", "faster"):
                lines.append(f"- {r['case']} / {r['method']} / {_label(r)}: **{v['verdict']}** "
                             + ", ".join(f"{k} {d['old']} -> {d['new']}" for k, d in v["fields"].items()
                                         if d["verdict"] == v["verdict"]))
        lines.append("")
    if figures:
        lines += ["## Figures", ""] + [f"![{Path(f).stem}]({Path(f).name})" for f in figures] + [""]
    return "\n".join(lines)
