"""Where a scenario's fields are defined: the extent of gridded data, and currents
that are not finite.

Outside its grid CasADi's B-spline is 0 (and the linear interpolant extrapolates), so nothing evaluated there may
be reported: the simulator ends a run that leaves the data (status
``left_grid``), the OCP and the hybrid bound their nodes to the planner's data,
and a start or goal off the data is bad input (:class:`~apf_ocp.scenario.Scenario`).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ScenarioError
from .fields import ExpressionField


def stopping(grids) -> list:
    """The grids whose border ends a run (``outside = "stop"``)."""
    return [g for g in grids if g.outside == "stop"]


def grid_bounds(grids, nx: int) -> tuple[list, list]:
    """State bounds (lbx, ubx) that keep x and y on every stopping grid (inf elsewhere)."""
    lbx, ubx = [-math.inf] * nx, [math.inf] * nx
    for g in stopping(grids):
        lbx[0], ubx[0] = max(lbx[0], float(g.x[0])), min(ubx[0], float(g.x[-1]))
        lbx[1], ubx[1] = max(lbx[1], float(g.y[0])), min(ubx[1], float(g.y[-1]))
    return lbx, ubx


def left_grids(grids, positions, times) -> tuple[int, str]:
    """(index of the first point off a stopping grid, or -1; what happened, in words).
    ``positions`` is 2 x n [m], ``times`` n [s]."""
    P = np.asarray(positions, float)
    T = np.broadcast_to(np.asarray(times, float), (P.shape[1],))
    for k in range(P.shape[1]):
        if not np.all(np.isfinite(P[:, k])):  # a diverging state is the divergence rule's, not the grid's
            continue
        for g in stopping(grids):
            off = g.outside_of(P[0, k], P[1, k], T[k])
            if off:
                what = "ran past the end of" if off.startswith("t ") else "left"
                return k, (f"{what} the gridded data {g.label} at ({P[0, k]:.2f}, {P[1, k]:.2f}) m, "
                           f"t = {T[k]:.3f} s: {off}")
    return -1, ""


def check_current(model, points, where: str, t: float = 0.0) -> None:
    """Raise ScenarioError, naming the current's key and the point, where the true current
    is not finite at one of ``points`` (2 x n) [m] at time t [s] (e.g. u = "1/(x-80)" at x = 80)."""
    P = np.asarray(points, float)
    for p in P.T:
        if not np.all(np.isfinite(p)):
            continue
        uv = np.asarray(model.current(p, t)).ravel()
        if not np.all(np.isfinite(uv)):
            sc = model.scenario
            expression = any(isinstance(f, ExpressionField) for f in getattr(sc.current, "parts", (sc.current,)))
            key = ("stream.u" if not np.isfinite(uv[0]) else "stream.v") if expression else "current"
            raise ScenarioError(f"the current is {uv[0]:g}, {uv[1]:g} (not finite) at ({p[0]:.6g}, {p[1]:.6g}) m, "
                                f"{where}", key, sc.source)
