"""Richardson extrapolation of the time-to-go grid: second order where T is smooth.

The semi-Lagrangian scheme (:mod:`apf_ocp.zermelo.hjb`, the goal's cone factored out) is first
order: where T is smooth its nodal error is e(h) = c h + O(h^2) with c a smooth function of the
node.  Solving the same problem on the grid of every other node (spacing 2h: the same current,
running cost and islands, sampled there; :func:`coarse_grid`) gives T_2h = T + 2 c h + O(h^2), so

    T_R = T_h + I(T_h - T_2h)

cancels the first-order term; the difference (c h + O(h^2), smooth) is taken on the coarse nodes
and I is bilinear interpolation onto the fine nodes (:func:`coarse_on_fine`: a coarse node's
value, or the mean of two or four).  Interpolating the difference, not T_2h, keeps T's own
interpolation error (large at the goal's cone, T ~ |r - g|) out: 2 T_h - I(T_2h) spoils a uniform
current's nearly exact field (0.0033 s instead of 0.0002 s on a 0.25 m grid).  Where T is not smooth (where two
characteristics meet, the edge of the reachable set, the shadow of an island) the expansion does
not hold and extrapolation can overshoot, so T_R is taken (:func:`richardson`) only at fine nodes
whose coarse cell has reachable corners and where the correction |I(T_h - T_2h)| is at most
``MAX_CORRECTION`` of T_h plus a slack (hjb.solve_zermelo: two coarse cells of travel at the boat's
slowest speed); elsewhere T_h stands, and so does it on a last fine row or column that the coarse
grid does not reach (an even number of nodes).  Measured on Betts's Zermelo problem and a shear
current (docs/time_to_go.md, tests/test_hjb_order.py).

Imports NumPy only (hjb.py runs the two solves and imports this module).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

#: extrapolate only where the fine and coarse grids differ by at most this fraction of T (plus the slack)
MAX_CORRECTION = 0.1


def coarse_grid(grid):
    """The grid of every other node of ``grid`` (an hjb.ZermeloGrid, from its first node), the same
    problem on it."""
    def half(a):
        return None if a is None else np.asarray(a)[::2, ::2]
    return replace(grid, x=np.asarray(grid.x)[::2], y=np.asarray(grid.y)[::2], u=half(grid.u), v=half(grid.v),
                   blocked=half(grid.blocked), cost=half(grid.cost))


def coarse_on_fine(coarse: np.ndarray, shape: tuple) -> np.ndarray:
    """The coarse grid's values (every other node of a grid of ``shape`` (ny, nx)) bilinearly on
    the fine nodes: a coarse node's value on it, the mean of two or four between; +inf on a last
    fine row or column beyond the coarse grid."""
    ny, nx = shape
    cy, cx = coarse.shape
    rows = np.full((cy, nx), np.inf)
    rows[:, ::2] = coarse
    rows[:, 1:2 * cx - 2:2] = 0.5 * (coarse[:, :-1] + coarse[:, 1:])
    out = np.full((ny, nx), np.inf)
    out[::2] = rows
    out[1:2 * cy - 2:2] = 0.5 * (rows[:-1] + rows[1:])
    return out


def richardson(fine: np.ndarray, coarse: np.ndarray, limit: float, slack: float, keep=None, floor=None):
    """(T_R (ny, nx) [s], the share of the reachable fine nodes that took it): T_R = T_h + I(T_h - T_2h),
    the difference taken on the coarse nodes (where both are below ``limit``; above it: unreachable, or
    a blend with the unreachable placeholder) and interpolated (:func:`coarse_on_fine`), where the node
    is not in ``keep`` (islands, the goal's exact seeds) and |I(T_h - T_2h)| <= MAX_CORRECTION T_h +
    ``slack`` [s]; T_h elsewhere (module docstring).  T_R is clipped below at ``floor`` (ny, nx) [s],
    the least time any path can take (else 0)."""
    on_coarse = fine[::2, ::2]
    ok = (on_coarse < limit) & (coarse < limit)
    difference = np.where(ok, on_coarse - coarse, np.inf)
    step = coarse_on_fine(difference, fine.shape)
    with np.errstate(invalid="ignore"):
        small_step = np.isfinite(step) & (np.abs(step) <= MAX_CORRECTION * fine + slack)
    use = (fine < limit) & small_step & (fine > 0)
    if keep is not None:
        use &= ~np.asarray(keep, bool)
    least = 0.0 if floor is None else floor
    out = np.where(use, np.maximum(fine + np.where(use, step, 0.0), least), fine)
    share = float(use.sum()) / max(int((fine < limit).sum()), 1)
    return out, share
