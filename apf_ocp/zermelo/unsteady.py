"""The arrival-time field in a current that changes in time: T(x, y, t) [s], the least
time (the least integral of the running cost) to reach the goal starting at (x, y) at time t.

It is the viscosity solution of the time-dependent HJB equation

    dT/dt + min over headings a of [ (U(r, t) + V(a) a) . grad T ] + cost = 0,

T = 0 at the goal, solved backward in time by discrete dynamic programming on uniform
time slices t_0 < ... < t_K (semi-Lagrangian, bilinear in space):

    T_k(x) = min over headings a of [ cost(x) tau + T_{k+1}(x + tau (U(x, t_k + tau/2) + V(a) a)) ],

tau = t_{k+1} - t_k.  Exactly what is computed (:func:`solve_unsteady`):

- The latest slice T_K is the steady field (:func:`~apf_ocp.zermelo.hjb.solve_zermelo`)
  in the current frozen at t_K: past the span the current is taken as steady.
- The step: tau = CELLS_PER_STEP cells of travel at the fastest ground speed (the boat's
  fastest speed plus the fastest current sampled at CURRENT_SAMPLES times of the span),
  shortened so that K tau is the span exactly.
- Each slice is one vectorised NumPy pass over every node (no sweeps: T_{k+1} is known):
  every FULL_EVERY-th slice (the first included) tries all HEADINGS headings, the others
  the 2 WINDOW + 1 about each node's best heading of the slice after (1.7-1.8x faster;
  identical on problems/examples/tidal_reversal.toml, at most 0.065 s higher behind the
  islands of tidal_strait.toml); the best is refined, as the steady solver does, at the
  vertex of the parabola through it and its neighbours (that heading's own speed V(a*)).
- The current of a step is read at the node at the step's mid time t_k + tau / 2.
- Nodes within two cells of the goal, and nodes that reach it within the step, take the
  exact time in their own current at that mid time, taken as uniform (|d - c T| = V T; a
  node the step would carry past the goal stops there); islands are walls (UNREACHABLE); a
  foot off the grid blends with UNREACHABLE padding (discarded); a time past the span plus
  20 box diagonals at the slowest speed is UNREACHABLE.  Slices every ``stride`` steps are
  kept (at most MAX_SLICES), so the stored axis may end with a shorter interval.

The accuracy argument.  Each step makes three errors: (i) the bilinear interpolation of
T_{k+1} at the foot, O(h^2) (h the cell) at most, zero at nodes; (ii) the foot's position:
the mid-time current makes the foot exact to O(tau^3) in time for a spatially uniform
current, and the current's change across the foot's cell is O(tau^2 |grad U|), the steady
scheme's first-order treatment; (iii) the heading held over tau, O(tau^2).  Over T / tau
steps these sum to O(h^2 / tau + tau + tau |grad U| T): with tau at a few cells of travel
(tau ~ h / speed) every term is O(h), first order, as the steady field.  (T's cone has
curvature 1 / (V r) at r from the goal, so (i) summed over the steps is
(h / 8 c) ln(T / tau), c the cells per step: O(h log(1/h)).)  A shorter tau lets the
interpolation error grow as h^2 / tau (more steps, each smearing T), a longer one lets the
held heading and the frozen current cost more.  Measured (a uniform current reversing in
time, the largest error at 12 nodes and start times): 2 cells per step 0.47 s / 0.33 s /
0.20 s at h = 1 / 0.5 / 0.25 m on 16 s crossings, 3 cells 0.34 / 0.21 / 0.13 s, 4 cells
0.33 / 0.19 / 0.11 s (order 0.7-0.8, the log); 3 is kept, a step under a quarter of the
narrowest water's default 8 cells.  Monotone (a minimum of positive-weight averages of
T_{k+1}) and consistent, so it converges to the viscosity solution.
tests/test_time_to_go_unsteady.py and docs/time_to_go.md.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..world.splines import not_a_knot, pad_axis, pad_values, spline_coefficients
from .hjb import solve_zermelo
from .problem import SWEEP_TOL, UNREACHABLE, ZermeloGrid, uniform_time

#: headings tried per node per slice (the best is refined by a parabola through it and its neighbours)
HEADINGS = 48
#: cells of travel per time step at the fastest ground speed (the accuracy argument above)
CELLS_PER_STEP = 3.0
#: times the current is sampled at for its fastest speed (the step's bound)
CURRENT_SAMPLES = 17
#: headings each side of a node's best heading of the slice after that a slice tries (a window) ...
WINDOW = 4
#: ... except every FULL_EVERY-th slice (the first from the steady one included), which tries all
FULL_EVERY = 8
#: slices kept for the interpolant (every ``stride`` steps).  Its coefficients are slices x cells, and
#: every symbolic derivative of the RH NLP copies them: measured on tidal_reversal.toml (201 x 182
#: cells), 53 slices built the default hybrid in 60 s (its Hessians 36 s), 16 in 25 s with the field
#: solve included, the same t_f (28.755 s) and final state to 1e-4
MAX_SLICES = 16
#: nodes per NumPy block of a slice (bounds the temporaries: nodes x HEADINGS doubles each)
BLOCK = 1024
#: cells of UNREACHABLE padding round a slice (more than a foot travels: CELLS_PER_STEP)
PAD = 4


@dataclass
class UnsteadyGrid:
    """The problem: node coordinates ``x`` (nx,), ``y`` (ny,) [m]; ``current(t)`` -> (u, v),
    each (ny, nx) [m/s], the current at the nodes at time t [s]; the boat's ``speed`` [m/s]
    (a number, or a vectorised function of the heading [rad]); the ``goal`` [m];
    ``blocked`` (ny, nx) island nodes; ``cost`` (ny, nx) the running cost (None: 1);
    ``t0``, ``t1`` the span [s] of the field."""
    x: np.ndarray
    y: np.ndarray
    current: object
    speed: object
    goal: tuple
    t0: float
    t1: float
    blocked: np.ndarray | None = None
    cost: np.ndarray | None = None

    def speed_of(self, theta):
        """The speed through the water [m/s] at heading(s) ``theta`` [rad]."""
        return self.speed(theta) if callable(self.speed) else self.speed + 0.0 * np.asarray(theta, float)


def time_step(grid: UnsteadyGrid) -> tuple[float, int]:
    """(tau [s], K): CELLS_PER_STEP cells at the fastest ground speed, K tau = the span."""
    h = min(grid.x[1] - grid.x[0], grid.y[1] - grid.y[0])
    fastest = 0.0
    for t in np.linspace(grid.t0, grid.t1, CURRENT_SAMPLES):
        u, v = grid.current(float(t))
        fastest = max(fastest, float(np.max(np.hypot(u, v))))
    vmax = float(np.max(grid.speed_of(np.linspace(0.0, 2 * math.pi, 73))))
    steps = max(1, int(math.ceil((grid.t1 - grid.t0) * (vmax + fastest) / (CELLS_PER_STEP * h))))
    return (grid.t1 - grid.t0) / steps, steps


def _slice(T_next, grid, X, Y, u, v, cost, tau, heads, speeds, previous=None):
    """(T_k, each node's best heading index) from T_{k+1} at every node (the module
    docstring), in blocks of BLOCK nodes: every heading, or with ``previous`` (the best
    headings of the slice after) the 2 WINDOW + 1 headings about each node's.  T_{k+1} is
    padded with PAD cells of UNREACHABLE, so a foot off the grid blends with it (a huge
    value the minimum discards) without a test per foot."""
    ny, nx = T_next.shape
    hx, hy = float(grid.x[1] - grid.x[0]), float(grid.y[1] - grid.y[0])
    padded = np.pad(T_next, PAD, constant_values=UNREACHABLE).ravel()
    width = nx + 2 * PAD
    # foot positions in padded cell units: node + tau (current + water velocity) / spacing
    fx0 = ((X - grid.x[0]) / hx + PAD + tau * u / hx).ravel()
    fy0 = ((Y - grid.y[0]) / hy + PAD + tau * v / hy).ravel()
    dfx, dfy = tau * speeds * heads[:, 0] / hx, tau * speeds * heads[:, 1] / hy
    H, step = len(speeds), 2 * math.pi / len(speeds)
    out, chosen = np.empty(X.size), np.empty(X.size, np.int64)
    offsets = np.arange(-WINDOW, WINDOW + 1)
    for lo in range(0, X.size, BLOCK):
        s = slice(lo, lo + BLOCK)
        n = len(fx0[s])
        candidates = np.broadcast_to(np.arange(H), (n, H)) if previous is None else (
            previous[s, None] + offsets) % H
        values = _bilinear(padded, width, ny + 2 * PAD, fx0[s, None] + dfx[candidates],
                           fy0[s, None] + dfy[candidates])
        j = np.argmin(values, axis=1)
        idx, m = np.arange(n), values.shape[1]
        k = candidates[idx, j]
        f1 = values[idx, j]
        if previous is None:  # every heading: the neighbours wrap round
            f0, f2 = values[idx, (j - 1) % m], values[idx, (j + 1) % m]
        else:  # a window: at its edge no refinement (the next full slice looks further)
            edge = (j == 0) | (j == m - 1)
            f0 = np.where(edge, f1, values[idx, np.clip(j - 1, 0, m - 1)])
            f2 = np.where(edge, f1, values[idx, np.clip(j + 1, 0, m - 1)])
        chosen[s] = k
        curvature = f0 - 2 * f1 + f2
        with np.errstate(divide="ignore", invalid="ignore"):
            shift = np.where(curvature > 1e-15, 0.5 * (f0 - f2) / curvature, 0.0)
        best = k * step + np.clip(shift, -1.0, 1.0) * step
        Vb = tau * np.asarray(grid.speed_of(best), float)
        refined = _bilinear(padded, width, ny + 2 * PAD, fx0[s] + Vb * np.cos(best) / hx,
                            fy0[s] + Vb * np.sin(best) / hy)
        out[s] = tau * cost.ravel()[s] + np.minimum(f1, refined)
    return np.minimum(out, UNREACHABLE).reshape(X.shape), chosen


def _bilinear(flat, width, height, fx, fy):
    """The padded grid ``flat`` (height x width, raveled) at the fractional cell positions
    (fx, fy), clamped to the padded box."""
    fx = np.clip(fx, 0.0, width - 1.000001)
    fy = np.clip(fy, 0.0, height - 1.000001)
    i, j = fx.astype(np.int64), fy.astype(np.int64)  # >= 0: truncation is the floor
    sx, sy = fx - i, fy - j
    c = j * width + i
    t00, t10 = flat.take(c), flat.take(c + 1)
    t01, t11 = flat.take(c + width), flat.take(c + width + 1)
    low = t00 + sx * (t10 - t00)
    return np.minimum(low + sy * (t01 + sx * (t11 - t01) - low), UNREACHABLE)


def solve_unsteady(grid: UnsteadyGrid, tol: float = SWEEP_TOL) -> tuple[np.ndarray, np.ndarray, dict]:
    """(t (nt,) [s], T (nt, ny, nx) [s], info): the kept slices of the module docstring
    (t[0] = t0, t[-1] = t1; UNREACHABLE where the goal cannot be reached).  info: "steps",
    "tau", "stride", the latest slice's steady "sweeps", "converged" (its sweeps settled),
    "steady_s" and "slices_s" [s]."""
    x, y = np.asarray(grid.x, float), np.asarray(grid.y, float)
    X, Y = np.meshgrid(x, y)
    h = min(x[1] - x[0], y[1] - y[0])
    near = np.hypot(X - grid.goal[0], Y - grid.goal[1]) <= 2.0 * h
    if not near.any():
        raise ValueError("the goal is not on the grid")
    blocked = np.zeros(X.shape, bool) if grid.blocked is None else np.asarray(grid.blocked, bool)
    cost = np.ones(X.shape) if grid.cost is None else np.asarray(grid.cost, float)
    tau, steps = time_step(grid)
    stride = max(1, int(math.ceil(steps / (MAX_SLICES - 1))))
    times = grid.t0 + tau * np.arange(steps + 1)
    times[-1] = grid.t1
    tic = time.perf_counter()
    u, v = grid.current(float(grid.t1))
    T, info = solve_zermelo(ZermeloGrid(x, y, u, v, grid.speed, grid.goal, blocked, cost), tol=tol)
    steady_s = time.perf_counter() - tic
    theta = np.linspace(0.0, 2 * math.pi, HEADINGS, endpoint=False)
    heads = np.column_stack([np.cos(theta), np.sin(theta)])
    speeds = np.broadcast_to(np.asarray(grid.speed_of(theta), float), theta.shape)
    speeds_all = np.asarray(grid.speed_of(np.linspace(0.0, 2 * math.pi, 73)), float)
    # a time above this is a blend with the UNREACHABLE placeholder, not a time (hjb.py's rule, plus the span)
    cutoff = grid.t1 - grid.t0 + 20.0 * math.hypot(x[-1] - x[0], y[-1] - y[0]) / max(
        float(speeds_all.min()), 1e-3 * float(speeds_all.max()))
    T = np.where(T < cutoff, T, UNREACHABLE)
    kept_t, kept = [times[-1]], [T]
    chosen = None  # the last full slice's best headings (the first slice is a full one)
    tic = time.perf_counter()
    for k in range(steps - 1, -1, -1):
        u, v = grid.current(float(times[k] + 0.5 * tau))
        full = (steps - 1 - k) % FULL_EVERY == 0
        T, chosen = _slice(T, grid, X, Y, u, v, cost, tau, heads, speeds, None if full else chosen)
        # the goal reached within the step (or within two cells): the straight, uniform-current time
        seed = uniform_time(grid.speed_of, grid.goal, X, Y, u, v) * cost
        T = np.where((near | (seed <= tau * cost)) & (seed < UNREACHABLE / 2), seed, T)
        T[blocked | (T >= cutoff)] = UNREACHABLE
        if k % stride == 0:
            kept_t.append(times[k])
            kept.append(T)
    slices_s = time.perf_counter() - tic
    t_axis, values = np.array(kept_t[::-1]), np.stack(kept[::-1])
    return t_axis, values, {"steps": steps, "tau": tau, "stride": stride, "sweeps": info["sweeps"],
                            "converged": bool(info["converged"]), "change": info["change"],
                            "steady_s": steady_s, "slices_s": slices_s}


def time_spline(x, y, t, values) -> ca.Function:
    """``point (x, y, t) -> T``: the tensor-product B-spline cubic in x and y (not-a-knot,
    the samples padded as :func:`apf_ocp.world.splines.spline_function` pads them) and
    linear in t (its coefficients along t are the slices themselves) through ``values``
    (nt, ny, nx) [s]; unreachable (non-finite) values are capped at 1.5 times the largest
    reachable one.  Inside the (x, y, t) box only: the caller clamps."""
    values = np.asarray(values, float)
    finite = np.isfinite(values)
    cap = 1.5 * float(values[finite].max()) if finite.any() else 1.0
    values = np.where(finite, values, cap)
    grid = [np.asarray(x, float), np.asarray(y, float)]
    padded = [pad_axis(a) for a in grid]
    # axes (x, y, t): one collocation solve per spatial axis for every slice at once
    coeffs = spline_coefficients(padded, pad_values(np.transpose(values, (2, 1, 0)), grid))
    knots = [list(not_a_knot(a)) for a in padded] + [[float(t[0])] + [float(s) for s in t] + [float(t[-1])]]
    point = ca.MX.sym("point", 3)
    value = ca.bspline(point, ca.DM(coeffs.ravel(order="F")), knots, [3, 3, 1], 1, {})
    return ca.Function("time_to_go_xyt", [point], [value], ["point"], ["T"], {"never_inline": True})
