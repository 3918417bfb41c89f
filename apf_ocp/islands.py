"""Islands: solid obstacles of the world, circles or rotated ellipses.

An island is physics, not guidance: the simulator ends a run that touches one
(status ``collision``), the OCP and the hybrid keep their plans outside, and the
APF and continuous laws get a repulsive term for each (``apf.island_weight``,
``apf.island_range``).  Guidance-only repulsive terms (``[[obstacles]]``, the
pseudo-obstacles of Table 3.5) are :mod:`apf_ocp.potentials`.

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

from .checks import number, vector2
from .errors import ScenarioError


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
#: hybrid keep outside every island, and the margin [m] they keep from its shore
PATH_SAMPLES = 4
PATH_MARGIN = 0.25


def path_constraints(islands, step, samples: int = PATH_SAMPLES, margin: float = PATH_MARGIN):
    """``state_path(x, u, dt, t) -> [g <= 0]`` for :class:`~apf_ocp.transcription.MultipleShooting`:
    the position at the node and at ``samples - 1`` points along the interval (the
    discrete model ``step`` over fractions of dt) lies outside each island grown by
    ``margin``, so the plan's path between nodes stays outside too (the check in
    tests/test_islands.py re-simulates plans at 0.01 s)."""
    def state_path(x, u, dt, t):
        g = []
        for j in range(samples):
            p = x[:2] if j == 0 else step(x, u, dt * j / samples, t)[:2]
            for island in islands:
                grown = (1.0 + margin / island.size) ** 2
                g.append(grown - island.level(p))
        return g
    return state_path if islands else None


def check_outside(islands, point, key) -> None:
    """Raise ScenarioError when ``point`` lies inside any island."""
    for i, island in enumerate(islands):
        if island.contains(point):
            raise ScenarioError(f"({point[0]:g}, {point[1]:g}) is inside island {i} (centre "
                                f"({island.center[0]:g}, {island.center[1]:g}))", key)
