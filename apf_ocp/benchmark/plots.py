"""The benchmark's figures: times per variant (min-max whiskers), a Dolan-More
performance profile over the cases, and time against nodes on log-log axes."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..sim.results import atomic_file
from .measure import primary_time


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _span(r):
    key = r.get("primary") or ""
    stem = "build" if key == "build_s" else key.replace("_median_s", "")
    lo, hi = r.get(f"{stem}_min_s"), r.get(f"{stem}_max_s")
    t = primary_time(r)
    return t, (lo if lo is not None else t), (hi if hi is not None else t)


def times_per_variant(records, path) -> str | None:
    """One panel per case x method: each variant's headline median, whiskers from min to max."""
    groups = {}
    for r in records:
        if primary_time(r) is not None and not r.get("nodes") and not r.get("horizon"):
            groups.setdefault((r["case"], r["method"]), []).append(r)
    if not groups:
        return None
    plt = _pyplot()
    n = len(groups)
    cols = min(3, n)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5.2 * cols, 4.2 * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    for ax, ((case, method), rows) in zip(axes.ravel(), groups.items()):
        t = np.array([_span(r) for r in rows])
        x = np.arange(len(rows))
        ax.bar(x, t[:, 0], color="tab:blue", alpha=0.7)
        ax.errorbar(x, t[:, 0], yerr=[t[:, 0] - t[:, 1], t[:, 2] - t[:, 0]], fmt="none", ecolor="k", capsize=3)
        ax.set_yscale("log")
        ax.set_xticks(x)
        ax.set_xticklabels([f"{r['variant']} ({(r.get('primary') or '').replace('_median_s', '')})" for r in rows],
                           rotation=60, ha="right", fontsize=7)
        ax.set_title(f"{case}: {method}", fontsize=9)
        ax.set_ylabel("median time [s] (whiskers: min-max)")
    fig.tight_layout()
    with atomic_file(path) as tmp:  # whole or absent, Ctrl-C or not
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return str(path)


def performance_profile(records, path) -> str | None:
    """Dolan-More: for each variant, the fraction of problems (case x method x size) it
    solves within a factor tau of the best variant's time; failures never count."""
    # like with like: the records whose headline is the most common measure (e.g. the default solve)
    kinds = {}
    for r in records:
        if r.get("status") == "converged" and primary_time(r):
            kinds[r.get("primary")] = kinds.get(r.get("primary"), 0) + 1
    if not kinds:
        return None
    kind = max(kinds, key=kinds.get)
    records = [r for r in records if r.get("primary") == kind]
    problems = {}
    for r in records:
        problems.setdefault((r["case"], r["method"], r.get("nodes"), r.get("horizon")), {})[r["variant"]] = r
    variants = sorted({r["variant"] for r in records})
    ratios = {v: [] for v in variants}
    for rows in problems.values():
        ok = {v: primary_time(r) for v, r in rows.items()
              if r.get("status") == "converged" and primary_time(r)}
        if not ok:
            continue
        best = min(ok.values())
        for v in variants:
            ratios[v].append(ok[v] / best if v in ok else math.inf)
    ratios = {v: x for v, x in ratios.items() if x and any(math.isfinite(y) for y in x)}
    if not ratios:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    finite = [y for x in ratios.values() for y in x if math.isfinite(y)]
    taus = np.logspace(0, math.log10(max(2.0, max(finite) * 1.2)), 200)
    for v, x in ratios.items():
        x = np.asarray(x)
        ax.plot(taus, [(x <= tau).mean() for tau in taus], drawstyle="steps-post", label=v)
    ax.set_xscale("log")
    ax.set_xlabel("tau: time within a factor tau of the fastest")
    ax.set_ylabel("fraction of problems (converged)")
    ax.set_ylim(0, 1.05)
    ax.set_title(f"performance profile: {kind.replace('_median_s', '')} time, "
                 f"{len(next(iter(ratios.values())))} problems (case x method x size)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_file(path) as tmp:  # whole or absent, Ctrl-C or not
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return str(path)


def fit_slope(nodes, times) -> float | None:
    """The least-squares slope of log(time) against log(nodes) (1: linear)."""
    pts = [(n, t) for n, t in zip(nodes, times) if n and t and t > 0]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def scaling(records) -> list:
    """Per case x method x variant with a nodes list: rows and the fitted slopes of the
    solve and of the time per iteration."""
    groups = {}
    for r in records:
        if r.get("nodes") and primary_time(r) is not None:
            groups.setdefault((r["case"], r["method"], r["variant"]), []).append(r)
    out = []
    for (case, method, variant), rows in groups.items():
        rows = sorted(rows, key=lambda r: r["nodes"])
        n = [r["nodes"] for r in rows]
        out.append({"case": case, "method": method, "variant": variant, "nodes": n,
                    "cold_s": [r.get("cold_median_s") for r in rows],
                    "per_iteration_s": [r.get("per_iteration_s") for r in rows],
                    "iterations": [r.get("cold_iterations") for r in rows],
                    "slope": fit_slope(n, [r.get("cold_median_s") for r in rows]),
                    "slope_per_iteration": fit_slope(n, [r.get("per_iteration_s") for r in rows])})
    return out


def time_against_nodes(fits, path) -> str | None:
    if not fits:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for f in fits:
        slope = "" if f["slope"] is None else f", slope {f['slope']:.2f}"
        line, = ax.loglog(f["nodes"], f["cold_s"], "o-", label=f"{f['case']} {f['variant']}: solve{slope}")
        if f["slope_per_iteration"] is not None:
            ax.loglog(f["nodes"], f["per_iteration_s"], "s--", color=line.get_color(), alpha=0.7,
                      label=f"per iteration, slope {f['slope_per_iteration']:.2f}")
    from matplotlib.ticker import NullFormatter
    nodes = sorted({n for f in fits for n in f["nodes"]})
    ax.set_xticks(nodes)
    ax.set_xticklabels([str(n) for n in nodes])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("nodes N")
    ax.set_ylabel("time [s] (median)")
    ax.set_title("OCP solve (one start) against nodes", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    with atomic_file(path) as tmp:  # whole or absent, Ctrl-C or not
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return str(path)


def draw_all(records, out_dir: Path) -> tuple[list, list]:
    """Every figure that has data; returns (paths, scaling fits)."""
    fits = scaling(records)
    paths = [times_per_variant(records, out_dir / "times.png"),
             performance_profile(records, out_dir / "profile.png"),
             time_against_nodes(fits, out_dir / "scaling.png")]
    return [p for p in paths if p], fits
