"""Islands: solid obstacles of the world, circles or rotated ellipses.

An island is physics, not guidance: the simulator ends a run that touches one
(status ``collision``), the OCP and the hybrid keep their plans outside, and the
APF and continuous laws get a repulsive term for each (``apf.island_weight``,
``apf.island_range``).  Guidance-only repulsive terms (``[[obstacles]]``, the
pseudo-obstacles of Table 3.5) are :mod:`apf_ocp.world.potentials`.

Every island is described by its level function

    q(p) = |A (p - c)|^2,   A = diag(1/a, 1/b) R(-angle),

which is 1 on the shore, below 1 inside and above 1 outside; it is the same
CasADi/NumPy expression for the plant's collision test, the NLP constraints and
the potential.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..checks import number, vector2
from ..errors import ScenarioError


#: the smallest semi-axis [m]: below it an island is no obstacle, and its level function overflows
MIN_SIZE = 1e-6


@dataclass(frozen=True)
class Island:
    """A circle (``radius`` [m]) or an ellipse (``semi_axes`` = (a, b) [m] along its
    own axes, turned by ``angle_deg`` counter-clockwise from +x) about ``center`` [m]."""
    center: tuple
    radius: float | None = None
    semi_axes: tuple | None = None
    angle_deg: float = 0.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "center", vector2(self.center, "islands.center"))
        if (self.radius is None) == (self.semi_axes is None):
            raise ScenarioError("give either radius (a circle) or semi_axes = [a, b] (an ellipse)", "islands")
        if self.radius is not None:
            r = number(self.radius, "islands.radius", positive=True, lo=MIN_SIZE)
            set_(self, "radius", r)
            set_(self, "semi_axes", (r, r))
            if self.angle_deg != 0.0:
                raise ScenarioError("a circle has no angle; use semi_axes for an ellipse", "islands.angle_deg")
        else:
            a, b = vector2(self.semi_axes, "islands.semi_axes")
            set_(self, "semi_axes", (number(a, "islands.semi_axes[0]", positive=True, lo=MIN_SIZE),
                                     number(b, "islands.semi_axes[1]", positive=True, lo=MIN_SIZE)))
        set_(self, "angle_deg", number(self.angle_deg, "islands.angle_deg"))

    @property
    def matrix(self) -> np.ndarray:
        """A with q(p) = |A (p - c)|^2 (rotation into the island's axes, then scaling)."""
        t = math.radians(self.angle_deg)
        a, b = self.semi_axes
        rot = np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])
        return np.diag([1.0 / a, 1.0 / b]) @ rot

    @property
    def size(self) -> float:
        """The smaller semi-axis [m]."""
        return min(self.semi_axes)

    def level(self, p):
        """q(p): 1 on the shore, < 1 inside (CasADi symbols or a NumPy (..., 2) array)."""
        if isinstance(p, (ca.SX, ca.MX, ca.DM)):
            d = ca.mtimes(ca.DM(self.matrix), p - ca.DM(self.center))
            return ca.sumsqr(d)
        d = (np.asarray(p, float) - np.asarray(self.center)) @ self.matrix.T
        return np.sum(d * d, axis=-1)

    def clearance(self, p):
        """An approximate distance from the shore [m]: (sqrt(q) - 1) times the smaller
        semi-axis (exact for a circle), negative inside."""
        q = self.level(p)
        root = ca.sqrt(q) if isinstance(q, (ca.SX, ca.MX, ca.DM)) else np.sqrt(q)
        return (root - 1.0) * self.size

    def contains(self, point) -> bool:
        return bool(self.level(np.asarray(point, float)) < 1.0)

    def segment_entry(self, p0, p1) -> float | None:
        """The first fraction s in [0, 1] where the segment p0 -> p1 meets the island,
        or None: in the island's unit-circle coordinates it is a quadratic in s."""
        d0 = (np.asarray(p0, float) - self.center) @ self.matrix.T
        d1 = (np.asarray(p1, float) - self.center) @ self.matrix.T
        e = d1 - d0
        a, b, c = float(e @ e), 2.0 * float(d0 @ e), float(d0 @ d0) - 1.0
        if c <= 0.0:
            return 0.0  # p0 is inside already
        if a == 0.0:
            return None
        disc = b * b - 4.0 * a * c
        if disc < 0.0:
            return None
        s = (-b - math.sqrt(disc)) / (2.0 * a)
        return s if 0.0 <= s <= 1.0 else None


#: points per interval (the node and evenly spaced ones after it) that the OCP and the
#: hybrid keep outside every island; the margin [m] they keep from its shore is
#: ``mission.island_margin`` (this default when none is given)
PATH_SAMPLES = 4
PATH_MARGIN = 0.25


def path_constraints(islands, step, samples: int = PATH_SAMPLES, margin: float = PATH_MARGIN):
    """``state_path(x, u, dt, t) -> [g <= 0]`` for :class:`~apf_ocp.model.transcription.MultipleShooting`:
    the path of an interval, sampled at the node and ``samples - 1`` points along it (the
    discrete model ``step`` over fractions of dt) and at its end, is a polyline whose every
    chord stays outside each island grown by ``margin`` [m].

    A chord p -> p' of length L (in the island's unit-circle coordinates, where the grown
    island is the disc of radius rho) misses the disc when both ends satisfy
    |p|^2 >= rho^2 + L^2 / 4: the nearest point of the chord's line is then at least rho
    from the centre, or lies beyond an end.  So the constraint holds between the samples
    too, whatever the interval's length: a plan cannot jump over a small rock between
    two nodes (tunnelling), and the true path departs from its chords only by their sag,
    which the margin covers (tests/test_islands.py re-simulates plans at 0.01 s).
    """
    def state_path(x, u, dt, t):
        points = [x[:2]] + [step(x, u, dt * j / samples, t)[:2] for j in range(1, samples + 1)]
        g = []
        for island in islands:
            A, c = ca.DM(island.matrix), ca.DM(island.center)
            grown = (1.0 + margin / island.size) ** 2
            local = [ca.mtimes(A, p - c) for p in points]
            for j in range(samples):
                half_chord = 0.25 * ca.sumsqr(local[j + 1] - local[j])
                g.append(grown + half_chord - ca.sumsqr(local[j]))
                g.append(grown + half_chord - ca.sumsqr(local[j + 1]))
        return g
    return state_path if islands else None


def check_margin(islands, point, key: str, margin: float, source=None) -> None:
    """Bad input when ``point`` (the start or the goal) lies within ``margin`` [m] of an
    island's shore: no plan that keeps the margin can leave or reach it."""
    for i, island in enumerate(islands):
        clear = float(island.clearance(np.asarray(point, float)))
        if clear < margin:
            where = "inside" if clear < 0 else f"{clear:.3g} m from the shore of"
            raise ScenarioError(f"({point[0]:g}, {point[1]:g}) is {where} island {i} (centre ({island.center[0]:g}, "
                                f"{island.center[1]:g})), within the {margin:g} m that the planners keep from every "
                                "shore (mission.island_margin)", key, source)


def blocked(scenario, margin: float, cells: int = 400) -> str | None:
    """Why no path joins the start to the goal, or None when one may: a flood fill from
    the start over the water (between the banks, on the planner's data) on a raster of
    about ``cells`` cells along the longer side, where a cell is land only when all its
    corners lie inside one island grown by ``margin`` (islands are convex), so the fill
    may find a way that is not there but never misses one wider than a cell."""
    islands = scenario.islands
    if not islands:
        return None
    pts = np.array([scenario.start, scenario.goal], float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    for island in islands:
        r = max(island.semi_axes) + margin
        lo, hi = np.minimum(lo, np.asarray(island.center) - r), np.maximum(hi, np.asarray(island.center) + r)
    pad = 0.05 * float(np.max(hi - lo)) + 1.0
    lo, hi = lo - pad, hi + pad
    if scenario.width is not None:
        lo[1], hi[1] = 0.0, scenario.width
    h = float(np.max(hi - lo)) / cells
    nx, ny = max(2, int(np.ceil((hi[0] - lo[0]) / h))), max(2, int(np.ceil((hi[1] - lo[1]) / h)))
    xs, ys = np.linspace(lo[0], hi[0], nx + 1), np.linspace(lo[1], hi[1], ny + 1)
    corners = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)  # (nx+1, ny+1, 2)
    land = np.zeros((nx, ny), bool)
    for island in islands:
        inside = island.level(corners) < (1.0 + margin / island.size) ** 2
        land |= inside[:-1, :-1] & inside[1:, :-1] & inside[:-1, 1:] & inside[1:, 1:]

    def cell(p):
        return (min(nx - 1, max(0, int((p[0] - lo[0]) / h))), min(ny - 1, max(0, int((p[1] - lo[1]) / h))))
    a, b = cell(scenario.start), cell(scenario.goal)
    if land[a] or land[b]:
        return None  # check_margin speaks of these
    seen = np.zeros_like(land)
    seen[a] = True
    front = [a]
    while front:  # breadth first, a whole front at a time
        fx, fy = np.array(front).T
        nxt = set()
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            gx, gy = fx + dx, fy + dy
            ok = (gx >= 0) & (gx < nx) & (gy >= 0) & (gy < ny)
            gx, gy = gx[ok], gy[ok]
            ok = ~land[gx, gy] & ~seen[gx, gy]
            seen[gx[ok], gy[ok]] = True
            nxt.update(zip(gx[ok].tolist(), gy[ok].tolist()))
        if seen[b]:
            return None
        front = list(nxt)
    return (f"no path joins the start to the goal: the islands, grown by mission.island_margin = {margin:g} m, "
            + ("close the river from bank to bank" if scenario.width is not None else "enclose one of them"))


def check_outside(islands, point, key) -> None:
    """Raise ScenarioError when ``point`` lies inside any island."""
    for i, island in enumerate(islands):
        if island.contains(point):
            raise ScenarioError(f"({point[0]:g}, {point[1]:g}) is inside island {i} (centre "
                                f"({island.center[0]:g}, {island.center[1]:g}))", key)
