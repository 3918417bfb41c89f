"""``apf-ocp sweep-report DIR``: a sweep's statistics as ``summary.md``, figures and
``results.parquet``.

- success (status ``converged``) per method with 95% Clopper-Pearson intervals, over
  all cases and against each swept parameter (grid values as they are, drawn values
  in quantile bins): ``success_<key>.png``;
- t_f over the reference method's t_f of the same group (box plots): ``tf_ratio.png``;
- the final misses, x-distance against final speed: ``misses.png``;
- every record flattened to columns (params.*, compute.*, counters.*) in Parquet, for
  pandas or polars (needs pyarrow, the ``[dist]`` extra).
"""
from __future__ import annotations

import json
import math
import os
from collections import defaultdict

import numpy as np

from ..errors import ScenarioError
from ..sim.results import atomic_file, write_text_atomic
from .store import RESULTS, read_records

CONFIDENCE = 0.95
BINS = 5


def _betacf(a, b, x, iterations=300, eps=1e-15):
    """The continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, iterations + 1):
        m2 = 2 * m
        for num in (m * (b - m) * x / ((a + m2 - 1) * (a + m2)), -(a + m) * (a + b + m) * x / ((a + m2) * (a + m2 + 1))):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < eps:
            break
    return h


def _betainc(a, b, x):
    """The regularized incomplete beta function I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def _binom_cdf(k, n, p):
    """P(X <= k) for X ~ Binomial(n, p) = I_{1-p}(n - k, k + 1)."""
    if k < 0:
        return 0.0
    if k >= n:
        return 1.0
    return _betainc(n - k, k + 1, 1.0 - p)


def _bisect(f, lo=0.0, hi=1.0):
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if f(mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a success probability from k of n:
    lower solves P(X >= k | p) = alpha/2, upper P(X <= k | p) = alpha/2."""
    if n <= 0:
        return 0.0, 1.0
    alpha = 1.0 - confidence
    lower = 0.0 if k == 0 else _bisect(lambda p: 1.0 - _binom_cdf(k - 1, n, p) >= alpha / 2)
    upper = 1.0 if k == n else _bisect(lambda p: _binom_cdf(k, n, p) <= alpha / 2)
    return lower, upper


def _flat(record: dict) -> dict:
    row = {}
    for key, value in record.items():
        if isinstance(value, dict):
            for k, v in value.items():
                row[f"{key}.{k}"] = v if not isinstance(v, (dict, list)) else json.dumps(v)
        elif isinstance(value, list):
            row[key] = json.dumps(value)
        else:
            row[key] = value
    return row


def save_figure(fig, path) -> None:
    """``fig`` to ``path`` (PNG at 110 dpi), whole or not at all (``atomic_file``)."""
    with atomic_file(path) as tmp:
        fig.savefig(tmp, dpi=110)


def write_parquet(records: list, path) -> str | None:
    """The records as one Parquet table (None when pyarrow is missing)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    rows = [_flat(r) for r in records]
    columns = sorted({k for r in rows for k in r})
    data = {}
    for c in columns:
        values = [r.get(c) for r in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int, float} and kinds:
            values = [None if v is None else float(v) for v in values] if float in kinds else values
        elif len(kinds) > 1:
            values = [None if v is None else str(v) for v in values]
        data[c] = values
    with atomic_file(path) as tmp:
        pq.write_table(pa.table(data), tmp)
    return str(path)


def _key(value) -> str:
    """A parameter value as a label (lists and tables as JSON)."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True)
    return repr(value)


def _number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _bins(values, exact=False):
    """(label per value, labels in order): the values themselves (numbers in numeric
    order) when ``exact`` (a grid key) or few, else BINS quantile bins of distinct edges."""
    distinct = {_key(v): v for v in values}
    if exact or len(distinct) <= 8 or not all(_number(v) for v in values):
        order = sorted(distinct, key=lambda k: (0, float(distinct[k]), k) if _number(distinct[k]) else (1, 0.0, k))
        return [_key(v) for v in values], order
    x = np.asarray(values, float)
    edges = np.unique(np.quantile(x, np.linspace(0, 1, BINS + 1)))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    digits = 3
    while digits < 12:
        names = [f"{edges[i]:.{digits}g} to {edges[i + 1]:.{digits}g}" for i in range(len(edges) - 1)]
        if len(set(names)) == len(names):
            break
        digits += 1
    return [names[i] for i in idx], names


def _ratios(records, reference):
    """{method: [t_f / the reference's t_f]} over pairs of converged records of one scenario."""
    def pair(r):
        return r.get("pair") or json.dumps([r.get("params"), r.get("repeat")], sort_keys=True)
    ref = {pair(r): r.get("t_f") for r in records if r["method"] == reference and r.get("status") == "converged"}
    out = defaultdict(list)
    for r in records:
        t, t_ref = r.get("t_f"), ref.get(pair(r))
        if r["method"] != reference and r.get("status") == "converged" and t and t_ref:
            out[r["method"]].append(t / t_ref)
    return out


def sweep_report(folder, log=None) -> dict:
    """Write summary.md, the figures and results.parquet in ``folder``; returns their paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = os.path.join(folder, RESULTS)
    if not os.path.isfile(path):
        raise ScenarioError(f"no {RESULTS} here (run apf-ocp sweep STUDY --out {folder} first)", source=folder)
    info_path = os.path.join(folder, "study.json")
    info = {}
    if os.path.isfile(info_path):
        try:
            with open(info_path, "rb") as fh:
                info = json.loads(fh.read())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"not valid JSON ({type(exc).__name__}); rerun apf-ocp sweep to rewrite it",
                                source=info_path) from None
        if not isinstance(info, dict):
            raise ScenarioError("expected a JSON object", source=info_path)
    every = list(read_records(folder).values())
    records = [r for r in every if isinstance(r.get("method"), str) and isinstance(r.get("params", {}), dict)
               and r.get("status") != "interrupted"]  # Ctrl-C's (older versions recorded it): no result
    ids = set(info.get("case_ids") or [])
    if ids:  # only this study's cases: a folder may keep records of an earlier version of the study
        records = [r for r in records if r["case_id"] in ids]
    skipped = len(every) - len(records)
    records.sort(key=lambda r: (str(r.get("group")), r["method"]))
    methods = list(dict.fromkeys([m.get("label") for m in info.get("methods", []) if isinstance(m, dict)]
                                 + sorted({r["method"] for r in records})))
    methods = [m for m in methods if m]
    grid_keys = set(info.get("grid") or {})
    swept = info.get("swept") or sorted({k for r in records for k in r.get("params", {}) if k != "draw"})
    out = {}
    lines = [f"# Sweep: {info.get('name', os.path.basename(os.path.abspath(folder)))}", "",
             info.get("description", ""), "",
             f"{len(records)} of {info.get('cases', '?')} cases recorded"
             + (f" ({skipped} other records in the folder left out: not this study's, or not records)" if skipped else "")
             + f"; success = status `converged`, with {CONFIDENCE:.0%} Clopper-Pearson intervals.", "",
             "| method | cases | success | 95% interval | errors | median t_f [s] | median x-miss [m] | median wall [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for m in methods:
        rs = [r for r in records if r["method"] == m]
        k = sum(r.get("status") == "converged" for r in rs)
        lo, hi = clopper_pearson(k, len(rs))
        med = (lambda key: f"{np.median([r[key] for r in rs if r.get(key) is not None]):.4g}"
               if any(r.get(key) is not None for r in rs) else "-")
        errors = sum(r.get("error") is not None for r in rs)
        lines.append(f"| {m} | {len(rs)} | {k / len(rs) if rs else 0:.3f} | {lo:.3f}-{hi:.3f} | {errors} | "
                     f"{med('t_f')} | {med('x_distance_from_goal')} | {med('wall_s')} |")
    statuses = sorted({r.get("status") or "error" for r in records})
    lines += ["", "Statuses:", "", "| method | " + " | ".join(statuses) + " |", "|---|" + "---|" * len(statuses)]
    for m in methods:
        rs = [r for r in records if r["method"] == m]
        lines.append(f"| {m} | " + " | ".join(str(sum((r.get('status') or 'error') == s for r in rs))
                                               for s in statuses) + " |")
    for key in swept:
        rows = [r for r in records if key in r.get("params", {})]
        if not rows:
            continue
        labels, order = _bins([r["params"][key] for r in rows], exact=key in grid_keys)
        fig, ax = plt.subplots(figsize=(7, 4))
        lines += ["", f"Success against `{key}`:", "", "| method | " + " | ".join(order) + " |",
                  "|---|" + "---|" * len(order)]
        for j, m in enumerate(methods):
            cells, xs, ys, lo_err, hi_err = [], [], [], [], []
            for i, b in enumerate(order):
                sel = [r for r, lab in zip(rows, labels) if lab == b and r["method"] == m]
                k = sum(r.get("status") == "converged" for r in sel)
                lo, hi = clopper_pearson(k, len(sel))
                p = k / len(sel) if sel else float("nan")
                cells.append(f"{k}/{len(sel)}")
                xs.append(i + (j - (len(methods) - 1) / 2) * 0.08)
                ys.append(p)
                lo_err.append(max(p - lo, 0) if sel else 0)
                hi_err.append(max(hi - p, 0) if sel else 0)
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
            ax.errorbar(xs, ys, yerr=[lo_err, hi_err], fmt="o-", capsize=3, label=m)
        ax.set_xticks(range(len(order)), order, rotation=20)
        ax.set_xlabel(key)
        ax.set_ylabel("success rate (converged)")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize=8)
        ax.set_title(f"success against {key} ({CONFIDENCE:.0%} Clopper-Pearson)")
        fig.tight_layout()
        name = f"success_{''.join(c if c.isalnum() else '_' for c in key)}.png"
        save_figure(fig, os.path.join(folder, name))
        plt.close(fig)
        out[f"success_{key}"] = os.path.join(folder, name)
        lines += ["", f"![success against {key}]({name})"]
    reference = info.get("reference")
    if reference:
        ratios = _ratios(records, reference)
        if ratios:
            fig, ax = plt.subplots(figsize=(7, 4))
            names = [m for m in methods if m in ratios]
            ax.boxplot([ratios[m] for m in names])
            ax.set_xticks(range(1, len(names) + 1), names)
            ax.axhline(1.0, color="0.5", lw=0.8)
            ax.set_ylabel(f"t_f / t_f of {reference}")
            ax.set_title("t_f relative to the reference (converged cases)")
            fig.tight_layout()
            save_figure(fig, os.path.join(folder, "tf_ratio.png"))
            plt.close(fig)
            out["tf_ratio"] = os.path.join(folder, "tf_ratio.png")
            lines += ["", f"t_f over `{reference}`'s, converged cases:", "", "| method | n | median | 90% | max |",
                      "|---|---|---|---|---|"]
            for m in names:
                v = np.asarray(ratios[m])
                lines.append(f"| {m} | {len(v)} | {np.median(v):.4f} | {np.quantile(v, 0.9):.4f} | {v.max():.4f} |")
            lines += ["", "![t_f ratio](tf_ratio.png)"]
    fig, ax = plt.subplots(figsize=(7, 4))
    for m in methods:
        rs = [r for r in records if r["method"] == m and r.get("x_distance_from_goal") is not None
              and r.get("final_speed") is not None]
        ax.scatter([max(r["x_distance_from_goal"], 1e-4) for r in rs], [max(r["final_speed"], 1e-4) for r in rs],
                   s=12, alpha=0.6, label=m)
    if any(len(c.get_offsets()) for c in ax.collections):
        ax.set_xscale("log")
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no record has a final position and speed", ha="center", transform=ax.transAxes)
    ax.set_xlabel("x-distance from the goal at the end [m] (floored at 1e-4)")
    ax.set_ylabel("final speed [m/s] (floored at 1e-4)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.set_title("final misses")
    fig.tight_layout()
    save_figure(fig, os.path.join(folder, "misses.png"))
    plt.close(fig)
    out["misses"] = os.path.join(folder, "misses.png")
    lines += ["", "![final misses](misses.png)", ""]
    errors = [r for r in records if r.get("error")]
    if errors:
        lines += ["Errors (first 10):", ""] + [f"- `{r['method']}` {r.get('params')}: {r['error']}" for r in errors[:10]]
    write_text_atomic(os.path.join(folder, "summary.md"), "\n".join(lines) + "\n")
    out["summary"] = os.path.join(folder, "summary.md")
    parquet = write_parquet(records, os.path.join(folder, "results.parquet"))
    if parquet:
        out["parquet"] = parquet
    elif log:
        log("no pyarrow: results.parquet not written (pip install \"apf-ocp[dist]\")")
    return out
