"""The world a trajectory figure is drawn on, one Axes at a time: the current as
streamlines over its speed colormap (with a colorbar), the banks, islands, sandbars and
guidance obstacles (each once in the legend), the wind arrow for sailboats, start and
goal, and axes that fit the river and the goal (a path that runs away is clipped, and
the figure says so).  Used by every figure: ``plots``, ``animate`` and the report."""
from __future__ import annotations

import math

import numpy as np

from ..model.model import compile_model

#: how far beyond the river and the goal a path may go before the axes stop following it
CLIP_FACTOR = 0.5
STYLES = ("tab:red", "tab:orange", "tab:green", "tab:purple", "black", "tab:brown", "tab:pink", "tab:olive")


def grid_eval(fn, X, Y, t=0.0):
    """``fn`` at the points (X, Y) [m] (and time t [s], for Functions of (r, t))."""
    pts = np.vstack([np.ravel(X), np.ravel(Y)])
    args = [pts] + ([t] if fn.n_in() > 1 else [])
    return np.asarray(fn.map(pts.shape[1])(*args))


def sandbars(field) -> list:
    """Every Sandbar inside a current (sums and scalings looked through)."""
    from ..world.fields import Sandbar
    if isinstance(field, Sandbar):
        return [field]
    out = []
    for name in ("parts", "field", "inner", "base"):
        inner = getattr(field, name, None)
        for f in (inner if isinstance(inner, (list, tuple)) else [inner] if inner is not None else []):
            out += sandbars(f)
    return out


def natural_box(scenario, margin=0.08):
    """((x0, x1), (y0, y1)) [m]: start, goal, islands, obstacles and the river between its
    banks, with a margin; in open water at least as wide as it is tall (and back)."""
    xs = [scenario.start[0], scenario.goal[0]]
    ys = [scenario.start[1], scenario.goal[1]]
    if scenario.width is not None:
        ys = [0.0, scenario.width]
        if max(xs) - min(xs) < scenario.width:
            mid = 0.5 * (max(xs) + min(xs))
            xs += [mid - scenario.width / 2, mid + scenario.width / 2]
    for island in scenario.islands:
        r = island.radius if island.radius is not None else max(island.semi_axes)
        xs += [island.center[0] - r, island.center[0] + r]
        ys += [island.center[1] - r, island.center[1] + r]
    for ob in scenario.obstacles:
        if hasattr(ob, "xc") and hasattr(ob, "yc"):
            xs.append(ob.xc)
            ys.append(ob.yc)
    dx, dy = max(xs) - min(xs), max(ys) - min(ys)
    size = max(dx, dy, 1.0)
    if scenario.width is None:  # a straight crossing in open water: a square view, not a hairline
        cx, cy = 0.5 * (max(xs) + min(xs)), 0.5 * (max(ys) + min(ys))
        half = 0.5 * size * (1 + 2 * margin)
        return (min(min(xs) - margin * size, cx - half), max(max(xs) + margin * size, cx + half)), \
            (min(min(ys) - margin * size, cy - half), max(max(ys) + margin * size, cy + half))
    my = 0.3 * margin * dy
    return (min(xs) - margin * dx, max(xs) + margin * dx), (min(ys) - my, max(ys) + my)


def _outside(x, y, xlim, ylim, tol=1e-6) -> bool:
    return bool((x < xlim[0] - tol).any() or (x > xlim[1] + tol).any() or (y < ylim[0] - tol).any()
                or (y > ylim[1] + tol).any())


def fit_axes(scenario, results, labels):
    """((x0, x1), (y0, y1), [labels of the paths clipped]): the natural box grown to the
    paths, but by at most CLIP_FACTOR of its size on each side; a path with points beyond
    the final view (or not finite) is clipped."""
    (x0, x1), (y0, y1) = natural_box(scenario)
    wx, wy = x1 - x0, y1 - y0
    lo_x, hi_x, lo_y, hi_y = x0 - CLIP_FACTOR * wx, x1 + CLIP_FACTOR * wx, y0 - CLIP_FACTOR * wy, y1 + CLIP_FACTOR * wy
    paths = []
    for r, label in zip(results, labels):
        x, y = np.asarray(r.trajectory["x"], float), np.asarray(r.trajectory["y"], float)
        ok = np.isfinite(x) & np.isfinite(y)
        paths.append((label, x[ok], y[ok], ok.all()))
        if ok.any():
            x0, x1 = max(min(x0, x[ok].min()), lo_x), min(max(x1, x[ok].max()), hi_x)
            if scenario.width is None:
                y0, y1 = max(min(y0, y[ok].min()), lo_y), min(max(y1, y[ok].max()), hi_y)
    pad_x, pad_y = 0.02 * (x1 - x0), (0.02 * (y1 - y0) if scenario.width is None else 0.0)
    xlim, ylim = (x0 - pad_x, x1 + pad_x), (y0 - pad_y, y1 + pad_y)
    clipped = [label for label, x, y, finite in paths if not finite or _outside(x, y, xlim, ylim)]
    return xlim, ylim, clipped


def flow_speed_max(scenario, xlim, ylim, times, n=16) -> float:
    """The current's largest speed [m/s] over the view at ``times`` (an animation's one scale)."""
    model = compile_model(scenario)
    X, Y = np.meshgrid(np.linspace(*xlim, n), np.linspace(*ylim, n))
    return max(float(np.max(np.hypot(*grid_eval(model.current, X, Y, t)[:2]))) for t in times)


def draw_flow(ax, scenario, xlim, ylim, t=0.0, n=48, colorbar=True, vmax=None):
    """The current at time t [s]: its speed as a colormap (and a colorbar), its direction
    as streamlines.  ``vmax`` [m/s] fixes the color scale (an animation's frames share
    one; the colorbar then names no time).  Returns the artists it drew (none in still
    water), so an animation can replace them."""
    model = compile_model(scenario)
    xs = np.linspace(*xlim, n)
    ys = np.linspace(*ylim, int(np.clip(n * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]), 12, 4 * n)))
    X, Y = np.meshgrid(xs, ys)
    uv = grid_eval(model.current, X, Y, t)
    U, V = uv[0].reshape(X.shape), uv[1].reshape(X.shape)
    if scenario.width is not None:  # no water beyond the banks
        land = (Y < 0.0) | (Y > scenario.width)
        U, V = np.where(land, np.nan, U), np.where(land, np.nan, V)
    speed = np.hypot(U, V)
    top = float(np.nanmax(speed)) if np.isfinite(speed).any() else 0.0
    top = max(top, vmax or 0.0)
    if top <= 1e-12:
        ax.set_facecolor("#eef4fa")
        return []
    before = set(ax.collections) | set(ax.patches)
    mesh = ax.contourf(X, Y, speed, levels=np.linspace(0.0, top, 21), cmap="Blues", zorder=0)
    if colorbar:
        when = "" if vmax is not None else f" at t = {t:.4g} s"
        ax.figure.colorbar(mesh, ax=ax, shrink=0.85, pad=0.02, label=f"current speed [m/s]{when}")
    ok = np.isfinite(U) & np.isfinite(V)
    ax.streamplot(xs, ys, np.where(ok, U, 0.0), np.where(ok, V, 0.0), color="0.35", linewidth=0.6, density=0.9,
                  arrowsize=0.9, zorder=1)
    drawn = [a for a in list(ax.collections) + list(ax.patches) if a not in before] + [mesh]
    return list(dict.fromkeys(drawn))  # once each: the contour set is among the collections too


def draw_features(ax, scenario, xlim, ylim):
    """Banks, islands, sandbars (1 sigma ellipses), obstacles, the wind, start and goal;
    each kind once in the legend."""
    if scenario.width is not None:
        for lo, hi in ((ylim[0], 0.0), (scenario.width, ylim[1])):
            if hi > lo:
                ax.axhspan(lo, hi, color="tan", alpha=0.9, zorder=2, label="bank" if lo == ylim[0] else None)
    a = np.linspace(0.0, 2.0 * np.pi, 120)
    unit = np.c_[np.cos(a), np.sin(a)]
    for i, island in enumerate(scenario.islands):
        shore = unit @ np.linalg.inv(island.matrix).T + np.asarray(island.center)
        ax.fill(shore[:, 0], shore[:, 1], color="sandybrown", ec="saddlebrown", alpha=0.95, zorder=3,
                label="island" if i == 0 else None)
    for i, bar in enumerate(sandbars(scenario.current)):
        ax.plot(bar.xc + bar.sigma_x * unit[:, 0], bar.yc + bar.sigma_y * unit[:, 1], color="goldenrod", ls="--",
                lw=1.0, zorder=3, label="sandbar (1 sigma)" if i == 0 else None)
    for i, ob in enumerate(o for o in scenario.obstacles if hasattr(o, "xc") and hasattr(o, "yc")):
        ax.plot(ob.xc, ob.yc, "X", color="crimson", mec="k", ms=9, zorder=6, label="obstacle (APF)" if i == 0 else None)
        if hasattr(ob, "radius"):
            ax.plot(ob.xc + ob.radius * unit[:, 0], ob.yc + ob.radius * unit[:, 1], color="crimson", ls=":", lw=1.2,
                    zorder=3)
    wind = scenario.wind
    if scenario.vehicle.sails and wind is not None and wind.speed > 0:
        d = math.radians(wind.direction_deg)
        size = 0.12 * min(xlim[1] - xlim[0], ylim[1] - ylim[0])
        cx, cy = xlim[0] + 0.12 * (xlim[1] - xlim[0]), ylim[1] - 0.14 * (ylim[1] - ylim[0])
        ax.annotate("", xy=(cx + size * math.cos(d) / 2, cy + size * math.sin(d) / 2),
                    xytext=(cx - size * math.cos(d) / 2, cy - size * math.sin(d) / 2),
                    arrowprops=dict(arrowstyle="-|>", color="darkgreen", lw=2.5), zorder=6)
        ax.plot([], [], color="darkgreen", lw=2.5, marker=">", label=f"wind {wind.speed:g} m/s, {wind.direction_deg:g} deg"
                + (" (varies)" if wind.varies else ""))
    ax.plot(*scenario.start, "s", color="limegreen", mec="k", ms=8, zorder=7, label="start A")
    ax.plot(*scenario.goal, "*", color="gold", mec="k", ms=14, zorder=7, label="goal B")


def path_label(result, label=None) -> str:
    t_f = result.t_f
    when = f"{t_f:.2f} s" if isinstance(t_f, (int, float)) and math.isfinite(t_f) else "n/a"
    return f"{label or result.method}: {result.status}, t_f = {when}"


def draw_paths(ax, results, labels):
    for i, (r, label) in enumerate(zip(results, labels)):
        short = len(r.trajectory["x"]) < 3  # a point or two: a marker, or it is invisible
        ax.plot(r.trajectory["x"], r.trajectory["y"], "-o" if short else "-", color=STYLES[i % len(STYLES)], lw=1.6,
                ms=4, zorder=5, label=path_label(r, label))


def draw_world(ax, scenario, results=(), labels=None, t=0.0, colorbar=True, limits=None, vmax=None):
    """Everything on one Axes; returns the clipped paths' labels (for the title).
    ``limits`` ((x0, x1), (y0, y1)) fixes the view (default: :func:`fit_axes`)."""
    labels = list(labels) if labels else [r.method for r in results]
    xlim, ylim, clipped = fit_axes(scenario, results, labels)
    if limits is not None:
        (xlim, ylim), clipped = limits, []
    ax.flow_artists = draw_flow(ax, scenario, xlim, ylim, t, colorbar=colorbar, vmax=vmax)
    draw_features(ax, scenario, xlim, ylim)
    draw_paths(ax, results, labels)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return clipped


def legend_below(ax, fontsize=7, fig_level=False):
    """The legend under the axes (or the whole figure), out of the river's way."""
    if fig_level:  # constrained layout makes room for an "outside" figure legend
        handles, labels = ax.get_legend_handles_labels()
        return ax.figure.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=fontsize)
    # below the tick labels and the x label, whatever the axes' height (the pad is in font sizes)
    return ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=3.2, ncol=2, fontsize=fontsize,
                     framealpha=0.9)


def clipped_note(clipped) -> str:
    return f" [{', '.join(clipped)}: path leaves the view, clipped]" if clipped else ""
