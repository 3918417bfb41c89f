"""Zermelo's minimum-time map on a grid: the viscosity solution of the HJB equation

    V |grad T| - U . grad T = 1,   T = 0 at the goal,

for a boat of speed V through the water in a steady current U (T [s] is the time to
reach the goal).  The scheme is semi-Lagrangian (discrete dynamic programming): at each
grid node x_i,

    T_i = min over headings a of [ cost_i tau + T(x_i + tau (U_i + V(a) a)) ],

with T between nodes by bilinear interpolation (a foot off the grid or a blend past
UNREACHABLE counts UNREACHABLE) after factoring out the goal's cone: T ~ |r - g| near the goal
is not smooth there, and its bilinear error spoils the order, so every foot value is

    T(foot) = T0(foot) + bilinear(T - T0)(foot) = bilinear(T)(foot) + [T0(foot) - bilinear(T0)(foot)],

T0 (:func:`cone_time`) the exact time to the goal in a uniform current equal to the current at
the goal (bilinear there), at the speed V in the direction to the goal (read, without atan2, from a
table over :func:`diamond_angle`).  The bracket does not depend on
T: it is added to the 48 feet's stored step costs and computed at the refined heading's foot
(0 for a foot off the grid).  The identity holds for any T, so with a running cost (T is then not
a time) and with islands the scheme stays the same dynamic programming, only the interpolated part
(T - T0) changes.  With a current at the goal as fast as the boat's slowest speed T0 is undefined
upstream: then T0 = 0, no correction (``info["cone"]`` False).  Exactly what is computed:

- The feet (:func:`_feet`, once, T-independent): for each sweep axis, node and each of the
  HEADINGS = 48 headings a_k = 2 pi k / 48, with V(a_k) from ``grid.speed_of``, the step
  tau = min(spacing across / |ground velocity across|, MAX_CELLS min(hx, hy) / |ground
  velocity|) (|g| = sqrt(gx^2 + gy^2)), which takes the foot to the next grid line across
  the sweep, capped at four cells of travel; the foot's bilinear corner and weights; tau
  times the running cost plus the cone's bracket (UNREACHABLE for a foot off the grid or a
  ground speed <= 1e-9 m/s).
- A node's update: the minimum m of the 48 values, the first best k, the vertex of the
  parabola through k - 1, k, k + 1 (shift clipped to one heading step; none unless the
  curvature exceeds 1e-15) as the refined heading a*, whose foot is recomputed with the
  speed V(a*) interpolated linearly in a table of SPEED_TABLE = 4096 + 1 speeds at
  2 pi j / 4096 (exact for a constant speed); the new T_i = min(T_i, m, value at a*).
  Fixed nodes (the goal's seed, islands) keep their value.
- Gauss-Seidel sweeps: rows up, rows down, columns up, columns down; a line takes its new
  values from the T before it (Jacobi along the line) and is written when a node moved by
  more than tol (1 + min(T, UNREACHABLE / 2)); a line is skipped while neither it nor its
  neighbours moved since its last update.  The sweeps stop when no node became reachable in
  the sweep (T below the cutoff, 20 box diagonals at the slowest speed) and no reachable T
  changed by more than tol (1 + max T), or after ``max_sweeps``.

The sweeps run in the compiled kernel (``sweeps.c``, built by :mod:`.kernel`: the feet,
the same operations in the same order, no fused multiply-add), or, without a C compiler or
with ``APF_OCP_HJB_KERNEL=numpy``, in NumPy (:func:`_numpy_sweeps`, one vectorized update
per line, 6-9x slower).  The two agree to the last bits of sin and cos (NumPy's and the
C library's), tested to 1e-9.  The scheme is monotone and consistent, so it
converges to the viscosity solution, with first-order error in the grid spacing
(:func:`solve_first_order`; the cone factored out, a clean c h: Betts's error halves with h).
Nodes within two cells of the goal start from the exact time in their own (locally uniform)
current.  :func:`solve_zermelo` by default also solves on every other node and
Richardson-extrapolates (:mod:`.extrapolate`): second order where T is smooth
(tests/test_hjb_order.py, docs/time_to_go.md).  With two cores or more, the coarse solve and the
columns' feet run in threads beside the fine solve (:func:`.kernel.in_background`; the kernel's calls
release the GIL): the same numbers, bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from . import kernel
from .extrapolate import coarse_grid, richardson
from .problem import UNREACHABLE, ZermeloGrid, checked, uniform_time  # noqa: F401 (re-exported)

#: headings tried per node (the best is then refined by a parabola through it and its neighbours)
HEADINGS = 48
#: the most cells a foot point may travel (a characteristic almost along the sweep's lines)
MAX_CELLS = 4.0
#: intervals of the speed table the refined heading's speed is interpolated in (:func:`speed_table`)
SPEED_TABLE = 4096
#: intervals of the table of speeds over the diamond angle that T0 reads (:func:`cone_speed_table`)
DIAMOND_TABLE = 4096


def _blend(t00, t10, t01, t11, sx, sy):
    """Bilinear blend of four corner values (an UNREACHABLE corner makes a huge value,
    which the sweeps' minimum discards, or :func:`solve_zermelo` marks as unreachable)."""
    value = (1 - sx) * ((1 - sy) * t00 + sy * t01) + sx * ((1 - sy) * t10 + sy * t11)
    return np.minimum(value, UNREACHABLE)


def interpolate(T, x0, y0, hx, hy, px, py):
    """Bilinear interpolation of T (ny, nx) at the points (px, py) [m] of a grid with corner
    (x0, y0) and spacing (hx, hy) [m]; UNREACHABLE off the grid."""
    ny, nx = T.shape
    fx, fy = (px - x0) / hx, (py - y0) / hy
    inside = np.isfinite(fx) & np.isfinite(fy) & (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
    fx, fy = np.where(inside, fx, 0.0), np.where(inside, fy, 0.0)
    i = np.clip(np.floor(fx).astype(int), 0, nx - 2)
    j = np.clip(np.floor(fy).astype(int), 0, ny - 2)
    sx, sy = np.clip(fx - i, 0.0, 1.0), np.clip(fy - j, 0.0, 1.0)
    value = _blend(T[j, i], T[j, i + 1], T[j + 1, i], T[j + 1, i + 1], sx, sy)
    return np.where(inside, value, UNREACHABLE)


def speed_table(grid) -> np.ndarray:
    """The boat's speed [m/s] at the SPEED_TABLE + 1 headings 2 pi j / SPEED_TABLE, j = 0..SPEED_TABLE
    (the last is the first again, up to the speed function's rounding): the refinement's speeds."""
    theta = np.linspace(0.0, 2 * math.pi, SPEED_TABLE + 1)
    return np.ascontiguousarray(np.broadcast_to(np.asarray(grid.speed_of(theta), float), theta.shape))


def tabulated_speed(table, theta):
    """The speed [m/s] at headings ``theta`` [rad] in [-2 pi, 4 pi), linear between the entries of
    :func:`speed_table` (the compiled kernel's rule, operation for operation)."""
    n = table.size - 1
    position = np.asarray(theta, float) * (n / (2 * math.pi))
    position = np.where(position < 0, position + n, np.where(position >= n, position - n, position))
    i = np.clip(np.floor(position).astype(np.int64), 0, n - 1)
    w = position - i
    return table[i] + w * (table[i + 1] - table[i])


def diamond_angle(dx, dy):
    """The direction of (dx, dy) as a position p in [0, 4] on the diamond |x| + |y| = 1, counter-clockwise
    from (1, 0) (p = 1 at (0, 1), 2 at (-1, 0), 3 at (0, -1)): monotone in the angle, one division and
    no atan2 (the kernel's ``diamond_angle``, operation for operation); 0 for (0, 0)."""
    dx, dy = np.asarray(dx, float), np.asarray(dy, float)
    s = np.abs(dx) + np.abs(dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        up = np.where(dx >= 0, dy / s, 1.0 + (-dx) / s)
        down = np.where(dx < 0, 2.0 + (-dy) / s, 3.0 + dx / s)
        return np.where(s > 0, np.where(dy >= 0, up, down), 0.0)


def cone_speed_table(grid) -> np.ndarray:
    """The boat's speed [m/s] at the DIAMOND_TABLE + 1 directions p = 4 j / DIAMOND_TABLE of
    :func:`diamond_angle`: the speeds T0 (:func:`cone_time`) interpolates in."""
    p = np.linspace(0.0, 4.0, DIAMOND_TABLE + 1)
    x = np.select([p < 1, p < 2, p < 3], [1 - p, 1 - p, p - 3], p - 3)  # the diamond's point at p
    y = np.select([p < 1, p < 2, p < 3], [p, 2 - p, 2 - p], p - 4)
    return np.ascontiguousarray(np.broadcast_to(np.asarray(grid.speed_of(np.arctan2(y, x)), float), p.shape))


def diamond_speed(table, p):
    """The speed [m/s] at diamond positions ``p`` in [0, 4], linear between the entries of
    :func:`cone_speed_table` (the kernel's ``diamond_speed``, operation for operation)."""
    n = table.size - 1
    position = np.asarray(p, float) * (n / 4.0)
    i = np.clip(np.floor(position).astype(np.int64), 0, n - 1)
    return table[i] + (position - i) * (table[i + 1] - table[i])


def factored_cone(grid) -> dict:
    """What factors the goal's cone out of T (module docstring): {"on", "goal" (gx, gy) [m],
    "current" (cu, cv) [m/s], the current bilinearly interpolated at the goal, "speeds"
    (:func:`cone_speed_table`), "nodes" T0 at the nodes (ny, nx) [s]}.  "on" is False (T0 = 0,
    no correction) when the current at the goal is as fast as the boat's slowest speed in
    "speeds" (a = V^2 - |c|^2 <= 1e-12 m^2/s^2 for some direction: T0 undefined upstream)."""
    x0, y0, hx, hy = grid.x[0], grid.y[0], grid.x[1] - grid.x[0], grid.y[1] - grid.y[0]
    gx, gy = float(grid.goal[0]), float(grid.goal[1])
    cu, cv = (float(interpolate(c, x0, y0, hx, hy, np.array([gx]), np.array([gy]))[0]) for c in (grid.u, grid.v))
    speeds = cone_speed_table(grid)
    cone = {"on": float(np.min(speeds)) ** 2 - (cu * cu + cv * cv) > 1e-12, "goal": (gx, gy), "current": (cu, cv),
            "speeds": speeds}
    X, Y = np.meshgrid(grid.x, grid.y)
    cone["nodes"] = np.ascontiguousarray(cone_time(cone, X, Y))
    return cone


def cone_time(cone, px, py):
    """T0 [s] at the points (px, py) [m]: the least root of |d - c T| = V T, the goal d away in
    the goal's current c (``cone``), V the speed in the direction from the point to the goal
    (the cone's "speeds", :func:`diamond_speed` at its :func:`diamond_angle`), as
    :func:`uniform_time` but c fixed; 0 when the cone is off.  (-b + sqrt(b^2 + a d^2)) / a for
    b <= 0, d^2 / (b + sqrt(...)) for b > 0 (no cancellation; the kernel's ``cone_time``,
    operation for operation).  Any smooth T0 factors the cone out exactly (module docstring):
    this one needs no atan2 (a quarter of the sailboat field's time went to it)."""
    px, py = np.asarray(px, float), np.asarray(py, float)
    if not cone["on"]:
        return np.zeros(np.broadcast(px, py).shape)
    (gx, gy), (cu, cv) = cone["goal"], cone["current"]
    dx, dy = gx - px, gy - py
    V = diamond_speed(cone["speeds"], diamond_angle(dx, dy))
    a = V * V - (cu * cu + cv * cv)
    b, d2 = dx * cu + dy * cv, dx * dx + dy * dy
    root = np.sqrt(b * b + a * d2)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(b > 0, d2 / (b + root), (root - b) / a)


def _candidates(T, grid, table, cone, rows, cols, theta, axis):
    """cost tau + T(foot) for heading angles ``theta`` (n,) at the nodes (rows, cols), the speed
    from ``table`` (:func:`tabulated_speed`), T(foot) factored by ``cone`` (:func:`factored_cone`).

    tau takes the foot point to the next grid line across ``axis`` (0: rows, the foot on
    the row above or below; 1: columns), so that in a sweep along that axis the foot lies
    on a line already updated and information crosses the grid in one sweep; tau is
    capped at MAX_CELLS cells of travel (a path almost along the line)."""
    hx, hy = grid.x[1] - grid.x[0], grid.y[1] - grid.y[0]
    U, Vc = grid.u[rows, cols], grid.v[rows, cols]
    speed = tabulated_speed(table, theta)
    gx = U + speed * np.cos(theta)
    gy = Vc + speed * np.sin(theta)
    g = np.sqrt(gx * gx + gy * gy)
    across, spacing = (np.abs(gy), hy) if axis == 0 else (np.abs(gx), hx)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.minimum(spacing / across, MAX_CELLS * min(hx, hy) / g)
        tau = np.where(g > 1e-9, tau, UNREACHABLE)
    px, py = grid.x[cols] + tau * gx, grid.y[rows] + tau * gy
    ny, nx = T.shape
    fx, fy = (px - grid.x[0]) / hx, (py - grid.y[0]) / hy
    inside = np.isfinite(fx) & np.isfinite(fy) & (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
    correction = np.where(inside, cone_time(cone, px, py)
                          - interpolate(cone["nodes"], grid.x[0], grid.y[0], hx, hy, px, py), 0.0)
    return (tau * grid.cost[rows, cols] + correction) + interpolate(T, grid.x[0], grid.y[0], hx, hy, px, py)


def _feet(grid, axis, cone):
    """For every node and each of the HEADINGS headings, what does not depend on T: the
    cost of the step to the foot point (tau times the running cost) plus the cone's correction
    T0(foot) - bilinear T0 (``cone``, :func:`factored_cone`), and the foot's bilinear stencil
    (flat corner index, weights), so a sweep only gathers and weighs T.  Arrays of
    shape (ny, nx, HEADINGS), the kernel's layout (``apf_zermelo_feet`` in sweeps.c computes
    the same)."""
    ny, nx = grid.u.shape
    hx, hy = grid.x[1] - grid.x[0], grid.y[1] - grid.y[0]
    theta = np.linspace(0.0, 2 * math.pi, HEADINGS, endpoint=False)
    speed = grid.speed_of(theta)
    gx = grid.u[..., None] + speed * np.cos(theta)
    gy = grid.v[..., None] + speed * np.sin(theta)
    g = np.sqrt(gx * gx + gy * gy)
    across, spacing = (np.abs(gy), hy) if axis == 0 else (np.abs(gx), hx)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.minimum(spacing / across, MAX_CELLS * min(hx, hy) / g)
        px, py = grid.x[None, :, None] + tau * gx, grid.y[:, None, None] + tau * gy
        fx, fy = (px - grid.x[0]) / hx, (py - grid.y[0]) / hy
    valid = (g > 1e-9) & np.isfinite(fx) & np.isfinite(fy) & (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
    fx, fy = np.where(valid, fx, 0.0), np.where(valid, fy, 0.0)  # a heading at rest over ground: no NaN stencil
    i = np.clip(np.floor(fx).astype(np.int64), 0, nx - 2)
    j = np.clip(np.floor(fy).astype(np.int64), 0, ny - 2)
    sx, sy = np.clip(fx - i, 0.0, 1.0), np.clip(fy - j, 0.0, 1.0)
    nodes = cone["nodes"].reshape(-1)
    c = j * nx + i
    with np.errstate(invalid="ignore"):
        correction = cone_time(cone, px, py) - _blend(nodes[c], nodes[c + 1], nodes[c + nx],
                                                                          nodes[c + nx + 1], sx, sy)
    tau = np.where(valid, tau * grid.cost[..., None] + correction, UNREACHABLE)  # the cost of the step
    return {"tau": tau, "corner": j * nx + i, "sx": sx, "sy": sy, "nx": nx}


def _gather(Tf, feet, sel):
    """cost tau + T(foot) for the HEADINGS headings at the nodes ``sel`` (an index into (ny, nx)): (n, HEADINGS)."""
    c, sx, sy = feet["corner"][sel], feet["sx"][sel], feet["sy"][sel]
    nx = feet["nx"]
    value = _blend(Tf[c], Tf[c + 1], Tf[c + nx], Tf[c + nx + 1], sx, sy)
    return feet["tau"][sel] + value


def _update(T, grid, table, cone, feet, sel, rows, cols, axis, fixed):
    """New values at the nodes (rows, cols): the minimum over the headings, refined by the
    vertex of the parabola through the best one and its neighbours."""
    values = _gather(T.reshape(-1), feet, sel)
    n = values.shape[0]
    k = np.argmin(values, axis=1)
    idx = np.arange(n)
    f0, f1, f2 = values[idx, (k - 1) % HEADINGS], values[idx, k], values[idx, (k + 1) % HEADINGS]
    curvature = f0 - 2 * f1 + f2
    step = 2 * math.pi / HEADINGS
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(curvature > 1e-15, 0.5 * (f0 - f2) / curvature, 0.0)
    refined = k * step + np.clip(shift, -1.0, 1.0) * step
    best = np.minimum(f1, _candidates(T, grid, table, cone, rows, cols, refined, axis))
    new = np.minimum(T[rows, cols], best)
    return np.where(fixed[rows, cols], T[rows, cols], new)


def _numpy_sweeps(T, grid, cone, fixed, tol, cutoff, max_sweeps):
    """The Gauss-Seidel sweeps of the module docstring on T (ny, nx) in place, in NumPy (one
    vectorized update per line): (sweeps, the last sweep's change [s])."""
    ny, nx = T.shape
    table = speed_table(grid)
    change, sweeps = math.inf, 0
    orders = [("row", range(ny)), ("row", range(ny - 1, -1, -1)), ("col", range(nx)), ("col", range(nx - 1, -1, -1))]
    feet = {"row": _feet(grid, 0, cone), "col": _feet(grid, 1, cone)}
    # a line depends only on itself and its two neighbours (its feet lie there): skip it while none changed
    changed = {"row": np.ones(ny, np.int64), "col": np.ones(nx, np.int64)}
    updated = {"row": np.zeros(ny, np.int64), "col": np.zeros(nx, np.int64)}
    clock = 1
    while sweeps < max_sweeps:
        before = T.copy()
        for kind, order in orders:
            count = ny if kind == "row" else nx
            for k in order:
                lo, hi = max(k - 1, 0), min(k + 2, count)
                if changed[kind][lo:hi].max() <= updated[kind][k]:
                    continue
                clock += 1
                updated[kind][k] = clock
                if kind == "row":
                    rows, cols, axis, sel = np.full(nx, k), np.arange(nx), 0, (k, slice(None))
                else:
                    rows, cols, axis, sel = np.arange(ny), np.full(ny, k), 1, (slice(None), k)
                old = T[rows, cols]
                new = _update(T, grid, table, cone, feet[kind], sel, rows, cols, axis, fixed)
                moved = np.abs(new - old) > tol * (1.0 + np.minimum(old, UNREACHABLE / 2))
                if moved.any():
                    T[rows, cols] = new
                    changed["row"][rows[moved]] = clock
                    changed["col"][cols[moved]] = clock
        sweeps += 1
        reach = T < cutoff
        if np.any(reach & (before >= cutoff)):  # the front still moves
            change = math.inf
        else:
            change = float(np.max(np.abs(T[reach] - before[reach]))) if reach.any() else 0.0
        if change <= tol * (1.0 + float(np.max(T[reach], initial=0.0))):
            break
    return sweeps, change


def _compiled_sweeps(library, T, grid, cone, fixed, tol, cutoff, max_sweeps):
    """:func:`_numpy_sweeps` in the compiled kernel (its feet computed there too)."""
    theta = np.linspace(0.0, 2 * math.pi, HEADINGS, endpoint=False)
    speed = grid.speed_of(theta)
    hx, hy = grid.x[1] - grid.x[0], grid.y[1] - grid.y[0]
    return kernel.sweeps(library, T, grid.x, grid.y, grid.u, grid.v, grid.cost, fixed, speed * np.cos(theta),
                         speed * np.sin(theta), speed_table(grid), cone, hx, hy, MAX_CELLS * min(hx, hy),
                         2 * math.pi / HEADINGS, tol, cutoff, max_sweeps)


def solve_zermelo(grid: ZermeloGrid, tol: float = 1e-9, max_sweeps: int = 200,
                  extrapolate: bool = True) -> tuple[np.ndarray, dict]:
    """T (ny, nx) [s] on ``grid`` and solver info {"sweeps", "change", "converged", "kernel"
    ("compiled" or "numpy"), "cone" (whether the cone was factored out)}: the first-order solve
    (:func:`solve_first_order`) Richardson-extrapolated with the solve on every other node
    (:mod:`.extrapolate`; info adds "coarse", the coarse solve's info, and "extrapolated", the
    share of reachable nodes that took the extrapolated value); ``extrapolate=False``: the
    first-order solve alone."""
    grid = checked(grid)
    small = coarse_grid(grid)
    coarse_too = extrapolate and len(small.x) >= 4 and len(small.y) >= 4
    # the coarse solve is independent of the fine one: in a second thread while the fine one runs
    rough = kernel.in_background(solve_first_order, small, tol, max_sweeps) if coarse_too else None
    fine, info = solve_first_order(grid, tol=tol, max_sweeps=max_sweeps)
    if not coarse_too:
        return fine, dict(info, extrapolated=0.0) if extrapolate else info
    try:
        rough, coarse = rough.result()
    except ValueError:  # the goal is not within two coarse cells of a node (it is in a dropped last cell)
        return fine, dict(info, extrapolated=0.0)
    speeds = grid.speed_of(np.linspace(0.0, 2 * math.pi, 73))
    h = min(grid.x[1] - grid.x[0], grid.y[1] - grid.y[0])
    slack = 4.0 * h / max(float(np.min(speeds)), 1e-9)
    X, Y = np.meshgrid(grid.x, grid.y)
    d = np.hypot(X - grid.goal[0], Y - grid.goal[1])
    keep = d <= 2.0 * h  # the exact seeds stay exact
    if grid.blocked is not None:
        keep |= np.asarray(grid.blocked, bool)
    # no path is faster than the straight line at the boat's fastest speed plus the fastest current
    fastest = float(np.max(speeds)) + float(np.max(np.hypot(grid.u, grid.v)))
    T, share = richardson(fine, rough, UNREACHABLE / 2, slack, keep, floor=d / fastest)
    return T, dict(info, coarse=coarse, extrapolated=share, converged=bool(info["converged"] and coarse["converged"]))


def solve_first_order(grid: ZermeloGrid, tol: float = 1e-9, max_sweeps: int = 200) -> tuple[np.ndarray, dict]:
    """The semi-Lagrangian solve of the module docstring alone (first order): T (ny, nx) [s] and
    the info of :func:`solve_zermelo` without "coarse" and "extrapolated"."""
    grid = checked(grid)
    x, y = grid.x, grid.y
    X, Y = np.meshgrid(x, y)
    h = min(x[1] - x[0], y[1] - y[0])
    T = np.full(X.shape, UNREACHABLE)
    # seed: nodes within two cells of the goal take the exact uniform-current time in their own current
    d = np.hypot(X - grid.goal[0], Y - grid.goal[1])
    near = d <= 2.0 * h
    if not near.any():
        raise ValueError("the goal is not on the grid")
    exact = uniform_time(grid.speed_of, grid.goal, X, Y, grid.u, grid.v)
    T[near] = np.where(exact < UNREACHABLE / 2, exact * grid.cost, UNREACHABLE)[near]
    fixed = near & (T < UNREACHABLE / 2)  # a seed that cannot reach the goal straight may still reach it round
    blocked = np.zeros(X.shape, bool) if grid.blocked is None else np.asarray(grid.blocked, bool)
    fixed |= blocked
    T[blocked] = UNREACHABLE
    # a time above this is a blend with the UNREACHABLE placeholder, not a time: a path 20 box
    # diagonals long at the boat's slowest speed
    speeds = grid.speed_of(np.linspace(0.0, 2 * math.pi, 73))
    cutoff = 20.0 * math.hypot(x[-1] - x[0], y[-1] - y[0]) / max(float(np.min(speeds)), 1e-3 * float(np.max(speeds)))
    cone = factored_cone(grid)
    library = kernel.load()
    if library is not None:
        sweeps, change = _compiled_sweeps(library, T, grid, cone, fixed, tol, cutoff, max_sweeps)
    else:
        sweeps, change = _numpy_sweeps(T, grid, cone, fixed, tol, cutoff, max_sweeps)
    T = np.where(T < cutoff, T, UNREACHABLE)
    return T, {"sweeps": sweeps, "change": change, "converged": change <= tol * (1.0 + float(
        np.max(T[T < cutoff], initial=0.0))), "kernel": "numpy" if library is None else "compiled",
        "cone": bool(cone["on"])}
