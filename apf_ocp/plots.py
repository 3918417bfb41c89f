"""Figures drawn from Results (never from private state): trajectories over the
current's speed contours and over the potential's contours (like Fig. 3.5/3.6)."""
from __future__ import annotations

import numpy as np

from .model import compile_model


def _grid_eval(fn, X, Y, t=0.0):
    """``fn`` at the points (X, Y) [m] (and time t [s], for Functions of (r, t))."""
    pts = np.vstack([X.ravel(), Y.ravel()])
    args = [pts] + ([t] if fn.n_in() > 1 else [])
    return np.asarray(fn.map(pts.shape[1])(*args))


def _domain(scenario, results, margin=0.08):
    xs = [scenario.start[0], scenario.goal[0]]
    ys = [scenario.start[1], scenario.goal[1]]
    for r in results:
        xs += [min(r.trajectory["x"]), max(r.trajectory["x"])]
        ys += [min(r.trajectory["y"]), max(r.trajectory["y"])]
    if scenario.width is not None:
        ys = [0.0, scenario.width]
        if max(xs) - min(xs) < scenario.width:
            mid = 0.5 * (max(xs) + min(xs))
            xs += [mid - scenario.width / 2, mid + scenario.width / 2]
    dx, dy = max(xs) - min(xs), max(ys) - min(ys)
    # with banks, a thin margin keeps a path that runs along a bank visible
    my = margin * dy * (1.0 if scenario.width is None else 0.03)
    return (min(xs) - margin * dx, max(xs) + margin * dx), (min(ys) - my, max(ys) + my)


def _draw_world(ax, scenario):
    """The islands, filled, with one legend entry."""
    a = np.linspace(0.0, 2.0 * np.pi, 120)
    for i, island in enumerate(scenario.islands):
        unit = np.c_[np.cos(a), np.sin(a)]
        shore = unit @ np.linalg.inv(island.matrix).T + np.asarray(island.center)
        ax.fill(shore[:, 0], shore[:, 1], color="sandybrown", alpha=0.8, zorder=3,
                label="island" if i == 0 else None)


def plot_trajectories(scenario, results, path, title=None, markers=None, labels=None):
    """Two panels: speed of the current |U| with the trajectories, and the guidance
    potential phi with the trajectories.  ``results`` is a list of Results."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model = compile_model(scenario)
    (x0, x1), (y0, y1) = _domain(scenario, results)
    X, Y = np.meshgrid(np.linspace(x0, x1, 120), np.linspace(y0, y1, 120))
    uv = _grid_eval(model.current, X, Y)
    speed = np.hypot(uv[0], uv[1]).reshape(X.shape)
    phi = _grid_eval(model.phi, X, Y).reshape(X.shape)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2), constrained_layout=True)
    panels = ((axes[0], speed, "current speed |U| [m/s]"), (axes[1], phi, "potential phi"))
    styles = ["b.-", "k-", "r--", "g-.", "m:", "c-"]
    for ax, field, label in panels:
        cs = ax.contour(X, Y, field, levels=15, cmap="cool", linewidths=0.8)
        ax.clabel(cs, fontsize=7, inline=True, fmt="%.3g")
        for i, r in enumerate(results):
            ax.plot(r.trajectory["x"], r.trajectory["y"], styles[i % len(styles)], ms=2, lw=1,
                    label=f"{labels[i] if labels else r.method} (t_f = {r.t_f:.2f} s)")
            cmd = r.extra.get("commanded_positions") if markers == "commanded" else None
            if cmd:
                ax.plot(cmd["x"], cmd["y"], "r^", ms=2, label="commanded (no current)")
        ax.plot(*scenario.start, "gs", label="start A")
        ax.plot(*scenario.goal, "r*", ms=10, label="goal B")
        _draw_world(ax, scenario)
        for obstacle in scenario.obstacles:
            if hasattr(obstacle, "radius"):
                a = np.linspace(0, 2 * np.pi, 100)
                ax.plot(obstacle.xc + obstacle.radius * np.cos(a), obstacle.yc + obstacle.radius * np.sin(a), "r-")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(label, fontsize=10)
    axes[0].legend(loc="best", fontsize=7)
    if title:
        fig.suptitle(title)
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
    all_results = [r for _, items in panels for _, r in items]
    (x0, x1), (y0, y1) = _domain(scenario, all_results)
    X, Y = np.meshgrid(np.linspace(x0, x1, 100), np.linspace(y0, y1, 100))
    for ax, (panel_title, items) in zip(axes.ravel(), panels):
        for label, r in items:
            ax.plot(r.trajectory["x"], r.trajectory["y"], ".-", ms=2, lw=0.8,
                    label=f"{label}: t_f {r.t_f:.1f} s, x-dist {r.x_distance_from_goal:.1f} m")
            cmd = r.extra.get("commanded_positions") if commanded else None
            if cmd:
                ax.plot(cmd["x"], cmd["y"], "r^", ms=2, label="commanded (no current)")
        ax.plot(*scenario.start, "gs")
        ax.plot(*scenario.goal, "r*", ms=10)
        _draw_world(ax, scenario)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_title(panel_title, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=6, loc="best")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_time_histories(result, path, title=None):
    """Speed, x(t) and y(t) of a Result (Figs. 3.18, 4.x)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(result.trajectory["t"])
    speed = np.hypot(result.trajectory["vx"], result.trajectory["vy"])
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True, constrained_layout=True)
    for ax, values, label in ((axes[0], speed, "speed [m/s]"), (axes[1], result.trajectory["x"], "x [m]"),
                              (axes[2], result.trajectory["y"], "y [m]")):
        ax.plot(t, values, "b.-", ms=2, lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
