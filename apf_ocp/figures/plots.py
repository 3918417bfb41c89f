"""Figures drawn from Results (never from private state): trajectories over the
current (streamlines on its speed, :mod:`apf_ocp.figures.world`) and over the potential's
contours (like Fig. 3.5/3.6), panels of a parametric study, and time histories."""
from __future__ import annotations

import math

import numpy as np

from ..model.model import compile_model
from .world import STYLES, clipped_note, draw_world, grid_eval, legend_below


def plot_trajectories(scenario, results, path, title=None, markers=None, labels=None, t=0.0):
    """Two panels: the world (the current at time t [s] with its colorbar, banks,
    islands, sandbars, obstacles, wind, start and goal) with the trajectories, and the
    guidance potential phi's contours with the same trajectories.  ``results`` is a
    list of Results; ``labels`` names them (default: their methods)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(labels) if labels else [r.method for r in results]
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.6), constrained_layout=True)
    clipped = draw_world(axes[0], scenario, results, labels, t=t)
    axes[0].set_title("current, features and paths", fontsize=10)
    (x0, x1), (y0, y1) = axes[0].get_xlim(), axes[0].get_ylim()
    X, Y = np.meshgrid(np.linspace(x0, x1, 120), np.linspace(y0, y1, 120))
    phi = grid_eval(compile_model(scenario).phi, X, Y).reshape(X.shape)
    ax = axes[1]
    finite = phi[np.isfinite(phi)]
    # levels over the bulk of phi: an island's or obstacle's repulsion would take every level
    levels = np.unique(np.percentile(finite, np.linspace(0, 92, 15))) if finite.size else 15
    cs = ax.contour(X, Y, phi, levels=levels if np.size(levels) > 1 else 15, cmap="viridis", linewidths=0.8)
    ax.clabel(cs, fontsize=7, inline=True, fmt="%.3g")
    for i, r in enumerate(results):
        ax.plot(r.trajectory["x"], r.trajectory["y"], "-", lw=1.4, color=STYLES[i % len(STYLES)], label=labels[i])
        cmd = r.extra.get("commanded_positions") if markers == "commanded" else None
        if cmd:
            for a in (ax, axes[0]):
                a.plot(cmd["x"], cmd["y"], "r^", ms=2, label="commanded (no current)" if a is axes[0] else None)
    ax.plot(*scenario.start, "s", color="limegreen", mec="k", ms=8)
    ax.plot(*scenario.goal, "*", color="gold", mec="k", ms=14)
    unit = np.c_[np.cos(np.linspace(0, 2 * np.pi, 120)), np.sin(np.linspace(0, 2 * np.pi, 120))]
    for island in scenario.islands:
        shore = unit @ np.linalg.inv(island.matrix).T + np.asarray(island.center)
        ax.fill(shore[:, 0], shore[:, 1], color="sandybrown", ec="saddlebrown", zorder=3)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_title("guidance potential phi", fontsize=10)
    legend_below(axes[0], fig_level=True)
    fig.suptitle((title or scenario.name) + clipped_note(clipped), fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_panels(scenario, panels, path, title=None, commanded=False):
    """One panel per (title, [(label, Result), ...]) over the current's speed
    contours: the parametric studies' figures (Figs. 3.7-3.11)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5.4 * cols, 5.0 * rows), constrained_layout=True, squeeze=False)
    for ax, (panel_title, items) in zip(axes.ravel(), panels):
        results = [r for _, r in items]
        clipped = draw_world(ax, scenario, results, [label for label, _ in items])
        for label, r in items:
            cmd = r.extra.get("commanded_positions") if commanded else None
            if cmd:
                ax.plot(cmd["x"], cmd["y"], "r^", ms=2, label="commanded (no current)")
        ax.set_title(panel_title + clipped_note(clipped), fontsize=9)
        legend_below(ax, fontsize=6)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def history_rows(result, scenario=None):
    """[(label, t, values, limit or None)] for a Result's time histories: the speed over
    ground, each control, and for a thrust vector its norm against vehicle.accel_max."""
    def floats(values):
        return np.array([np.nan if v is None else v for v in values], float)

    t = floats(result.trajectory["t"])
    rows = []
    if "vx" in result.trajectory and "vy" in result.trajectory:
        speed = np.hypot(floats(result.trajectory["vx"]), floats(result.trajectory["vy"]))
    else:  # a vehicle without a velocity state: from the positions
        speed = np.hypot(np.gradient(floats(result.trajectory["x"]), t), np.gradient(floats(result.trajectory["y"]), t)) \
            if len(t) > 1 else np.zeros(len(t))
    rows.append(("speed over ground [m/s]", t, speed, None))
    c = result.controls or {}
    tc = floats(c.get("t", []))
    names = [k for k in c if k != "t" and len(c[k]) and len(tc)]

    def held(v):  # each control holds until the next time; the last one until the end
        v = floats(v)
        times = tc[:len(v) + 1] if len(tc) > len(v) else np.r_[tc[:len(v)], t[-1] if len(t) else tc[-1]]
        return times, np.r_[v, v[-1:]] if len(v) else v

    for name in names:
        rows.append((name, *held(c[name]), None))
    if {"accel_x", "accel_y"} <= set(names):
        limit = getattr(getattr(scenario, "vehicle", None), "accel_max", None)
        if limit is None:
            limit = (result.settings.get("vehicle") or {}).get("accel_max")
        norm = np.hypot(floats(c["accel_x"]), floats(c["accel_y"]))
        rows.append(("thrust |a| [m/s^2]", *held(norm), limit if limit is not None and math.isfinite(limit) else None))
    return rows


def plot_time_histories(results, path, title=None, labels=None, scenario=None):
    """Time histories of one Result or several (one line each): the speed, the controls,
    and the thrust against its limit (dashed) where the vehicle has one (Figs. 3.18, 4.x)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = list(results) if isinstance(results, (list, tuple)) else [results]
    labels = list(labels) if labels else [r.method for r in results]
    per = [history_rows(r, scenario) for r in results]
    names = list(dict.fromkeys(name for rows in per for name, *_ in rows))
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.9 * len(names) + 0.8), sharex=True,
                             constrained_layout=True, squeeze=False)
    axes = axes.ravel()
    limits = set()
    for r_i, rows in enumerate(per):
        for name, t, values, limit in rows:
            ax = axes[names.index(name)]
            steps = {} if name.startswith("speed") else {"drawstyle": "steps-post"}  # controls are held
            ax.plot(t, values, lw=1.0, color=STYLES[r_i % len(STYLES)], label=labels[r_i], **steps)
            if limit is not None and (name, limit) not in limits:
                limits.add((name, limit))
                ax.axhline(limit, color="crimson", ls="--", lw=1.0, label="limit (vehicle.accel_max)")
    for ax, name in zip(axes, names):
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_overview(scenario, results, path, title=None, labels=None):
    """The world with the paths (left) beside their time histories (right): speed,
    controls, and the thrust against its limit; ``apf-ocp plot --histories``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = list(results)
    labels = list(labels) if labels else [r.method for r in results]
    per = [history_rows(r, scenario) for r in results]
    names = list(dict.fromkeys(name for rows in per for name, *_ in rows))
    fig = plt.figure(figsize=(14, max(6.5, 1.7 * len(names) + 1.5)), layout="constrained")
    grid = fig.add_gridspec(len(names), 2, width_ratios=[1.15, 1.0])
    world = fig.add_subplot(grid[:, 0])
    clipped = draw_world(world, scenario, results, labels)
    legend_below(world, fig_level=True)
    axes = [fig.add_subplot(grid[i, 1]) for i in range(len(names))]
    for i, rows in enumerate(per):
        for name, t, values, limit in rows:
            ax = axes[names.index(name)]
            color = STYLES[i % len(STYLES)]
            if name.startswith("speed"):
                ax.plot(t, values, lw=1.0, color=color)
            else:
                ax.plot(t, values, drawstyle="steps-post", lw=1.0, color=color)
            if limit is not None:
                ax.axhline(limit, color="crimson", ls="--", lw=1.0)
                ax.text(0.99, 0.92, "limit (vehicle.accel_max)", color="crimson", fontsize=7, ha="right",
                        va="top", transform=ax.transAxes)
    for ax, name in zip(axes, names):
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle((title or scenario.name) + clipped_note(clipped), fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
