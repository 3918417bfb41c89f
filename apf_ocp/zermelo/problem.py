"""Zermelo's problem on a grid (:class:`ZermeloGrid`), the checks of its arrays, and the closed-form
time in a uniform current (:func:`uniform_time`) that the steady solver (:mod:`.hjb`) and the
unsteady one (:mod:`.unsteady`) seed the goal's neighbourhood with."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import ScenarioError

#: a value this large is "unreachable" (kept finite so interpolation stays finite)
UNREACHABLE = 1e9
#: the sweeps' default stopping tolerance (relative: a sweep that changes no reachable T by more than
#: SWEEP_TOL (1 + max T) is the last).  On the Table 3.1 field (201 x 165 nodes, T up to 40 s) 1e-6 leaves
#: at most 3.7e-5 s against a 1e-10 solve, far below the grid's own error (about 1e-3 s), in 10 fine and
#: 8 coarse sweeps; 1e-7 took 11 and 8 sweeps (13 % more CPU) for 3.8e-6 s
SWEEP_TOL = 1e-6


@dataclass
class ZermeloGrid:
    """The problem on a grid: node coordinates ``x`` (nx,), ``y`` (ny,) [m], the current
    ``u``, ``v`` (ny, nx) [m/s], the boat's ``speed`` [m/s], the ``goal`` [m],
    ``blocked`` (ny, nx) nodes no path may use (islands; outside the banks is off the grid),
    and ``cost`` (ny, nx) the running cost per second (>= 1; None: 1, so T is a time).
    With a cost, T is the least integral of the cost to the goal, and the HJB equation
    reads V |grad T| - U . grad T = cost."""
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    speed: object  # [m/s]: a number, or a vectorized function of the heading angle [rad] (an anisotropic boat)
    goal: tuple
    blocked: np.ndarray | None = None
    cost: np.ndarray | None = None

    def speed_of(self, theta):
        """The speed through the water [m/s] at heading(s) ``theta`` [rad]."""
        return self.speed(theta) if callable(self.speed) else self.speed + 0.0 * np.asarray(theta)

    def running_cost(self) -> np.ndarray:
        return np.ones(self.u.shape) if self.cost is None else np.asarray(self.cost, float)


def uniform_time(speed_of, goal, X, Y, u, v) -> np.ndarray:
    """The least positive root T of |d - c T| = V T (the goal d away from (X, Y), c = (u, v) the
    local current taken as uniform, V = ``speed_of`` the heading towards the goal):
    (V^2 - |c|^2) T^2 + 2 (d . c) T - |d|^2 = 0.  With a current faster than the boat (a < 0)
    the goal is reachable downstream (d . c > 0, disc >= 0), at the smaller root; UNREACHABLE
    otherwise.  The steady seed (:func:`solve_first_order`) and the unsteady one share it."""
    V = speed_of(np.arctan2(goal[1] - Y, goal[0] - X))  # near the goal: heading at it
    a = V * V - (u * u + v * v)
    dx, dy = goal[0] - X, goal[1] - Y
    b, d2 = dx * u + dy * v, dx * dx + dy * dy
    disc = b * b + a * d2
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.where(np.abs(a) > 1e-12, (-b + np.sqrt(np.maximum(disc, 0.0))) / a,
                        np.where(b > 0, d2 / (2 * np.maximum(b, 1e-300)), UNREACHABLE))
    ok = (disc >= 0) & np.isfinite(root) & (root >= 0) & ((a > 1e-12) | (b > 0))
    return np.where(ok, root, UNREACHABLE)


def checked(grid: ZermeloGrid) -> ZermeloGrid:
    """``grid`` in float arrays, the running cost as one (ny, nx) array, its shapes checked (the
    compiled kernel reads them by index: a wrong shape would read past an array)."""
    x, y = np.asarray(grid.x, float), np.asarray(grid.y, float)
    shape = (len(y), len(x)) if x.ndim == 1 == y.ndim and len(x) >= 2 and len(y) >= 2 else None
    cost = 1.0 if grid.cost is None else np.asarray(grid.cost, float)
    cost = np.full(shape or (), float(cost)) if np.ndim(cost) == 0 else cost
    arrays = {"u": grid.u, "v": grid.v, "cost": cost, **({} if grid.blocked is None else {"blocked": grid.blocked})}
    for name, a in arrays.items():
        if shape is None or np.shape(a) != shape:
            raise ScenarioError(f"must be (len(y), len(x)) = {shape} with 1-D x, y of 2 nodes or more, got "
                                f"{np.shape(a)}", f"grid.{name}")
    return replace(grid, x=x, y=y, u=np.asarray(grid.u, float), v=np.asarray(grid.v, float),
                   cost=np.ascontiguousarray(arrays["cost"]))
