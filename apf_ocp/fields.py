"""Current fields and wind, written once as CasADi expressions.

Every field is a small frozen dataclass with ``velocity(x, y) -> (u, v)`` that
takes CasADi symbols (SX or MX) or floats and returns expressions.  The compiled
model (:mod:`apf_ocp.model`) turns them into :class:`casadi.Function` objects;
nothing else evaluates a field.  Units: positions in m, velocities in m/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca

from .checks import number
from .errors import ScenarioError
from .expressions import parse_expression


class Field:
    """Base class: a steady 2-D velocity field ``(x, y) -> (u, v)``."""

    def velocity(self, x, y):  # pragma: no cover - interface
        raise NotImplementedError

    def __add__(self, other: "Field") -> "SumField":
        return SumField((self, other))


@dataclass(frozen=True)
class ParabolicStream(Field):
    """Span-wise parabolic river profile, Eq. 3.1: U = 4 U_max (y/h)(h - y), along +x.

    ``width`` h [m] puts the banks at y = 0 and y = h; ``u_max`` [m/s] is the
    centre-line speed.
    """
    width: float
    u_max: float

    def __post_init__(self):
        number(self.width, "stream.width", positive=True)
        number(self.u_max, "stream.u_max", nonnegative=True)

    def velocity(self, x, y):
        return 4.0 * self.u_max * y * (self.width - y) / self.width ** 2, 0.0 * y


@dataclass(frozen=True)
class Sandbar(Field):
    """Gaussian speed-up over a sandbar, Eq. 3.2, along +x.

    U = u_max exp(-((x - xc)^2 / (2 sigma_x^2) + (y - yc)^2 / (2 sigma_y^2))).
    """
    xc: float
    yc: float
    sigma_x: float
    sigma_y: float
    u_max: float

    def __post_init__(self):
        for name in ("xc", "yc", "u_max"):
            number(getattr(self, name), f"stream.sandbars.{name}")
        number(self.sigma_x, "stream.sandbars.sigma_x", positive=True)
        number(self.sigma_y, "stream.sandbars.sigma_y", positive=True)

    def velocity(self, x, y):
        arg = (x - self.xc) ** 2 / (2 * self.sigma_x ** 2) + (y - self.yc) ** 2 / (2 * self.sigma_y ** 2)
        return self.u_max * ca.exp(-arg), 0.0 * y


@dataclass(frozen=True)
class Uniform(Field):
    """A uniform current (u, v) [m/s]."""
    u: float = 0.0
    v: float = 0.0

    def __post_init__(self):
        number(self.u, "stream.u")
        number(self.v, "stream.v")

    def velocity(self, x, y):
        return self.u + 0.0 * y, self.v + 0.0 * x


@dataclass(frozen=True)
class LinearShear(Field):
    """Linear shear along +x: U = u0 + rate * y  [u0 in m/s, rate in 1/s]."""
    u0: float = 0.0
    rate: float = 0.0

    def __post_init__(self):
        number(self.u0, "stream.u0")
        number(self.rate, "stream.rate")

    def velocity(self, x, y):
        return self.u0 + self.rate * y, 0.0 * x


@dataclass(frozen=True, eq=False)
class UserField(Field):
    """A user's Python callable ``(x, y) -> (u, v)`` of CasADi symbols.

    The callable is traced once into symbolic expressions when the model is
    compiled, so no Python runs at evaluation time and the field can be
    code-generated.  It must use CasADi operations (``casadi.sin``, ...),
    not NumPy or ``math`` on its arguments.
    """
    function: Callable
    label: str = "user"

    def velocity(self, x, y):
        try:
            out = self.function(x, y)
        except Exception as exc:  # the user's code: report, don't crash
            raise ScenarioError(f"user current callable failed on CasADi symbols: {exc}",
                                "current") from None
        if not isinstance(out, (tuple, list)) or len(out) != 2:
            raise ScenarioError("user current callable must return a pair (u, v)", "current")
        for part in out:
            if isinstance(part, float) and math.isnan(part):
                raise ScenarioError("user current callable returned NaN on CasADi symbols: use casadi "
                                    "functions (casadi.sin, ...), not math or numpy", "current")
        return out[0], out[1]


@dataclass(frozen=True)
class ExpressionField(Field):
    """A current given as two expression strings of x and y (safe parser, no eval).

    The strings are parsed when the field is made, so a bad one is a
    ScenarioError (key ``stream.u`` / ``stream.v``) before anything runs."""
    u: str = "0"
    v: str = "0"

    def __post_init__(self):
        self.velocity(ca.SX.sym("x"), ca.SX.sym("y"))

    def velocity(self, x, y):
        names = {"x": x, "y": y}
        return (parse_expression(self.u, names, "stream.u"),
                parse_expression(self.v, names, "stream.v"))


@dataclass(frozen=True)
class SumField(Field):
    """The sum of several fields, Eq. 3.3-3.4 (stream plus sandbars)."""
    parts: tuple = field(default_factory=tuple)

    def velocity(self, x, y):
        u, v = 0.0 * x, 0.0 * y
        for part in self.parts:
            du, dv = part.velocity(x, y)
            u, v = u + du, v + dv
        return u, v

    def __add__(self, other: Field) -> "SumField":
        return SumField(self.parts + (other,))


@dataclass(frozen=True)
class ScaledField(Field):
    """``scale`` times another field: the planner's model of the current.

    scale = 1 is full knowledge, 0 none (the thesis's planners), anything between
    a partly known current.
    """
    base: Field
    scale: float

    def velocity(self, x, y):
        u, v = self.base.velocity(x, y)
        return self.scale * u, self.scale * v


@dataclass(frozen=True)
class Wind:
    """Steady wind of ``speed`` W [m/s] from direction beta, Eq. 3.5.

    ``direction_deg`` is counter-clockwise from +x (the direction the wind blows to).
    """
    speed: float = 0.0
    direction_deg: float = 0.0

    def __post_init__(self):
        number(self.speed, "wind.speed", nonnegative=True)
        number(self.direction_deg, "wind.direction_deg")

    @property
    def direction(self) -> float:
        """beta in radians."""
        return math.radians(self.direction_deg)

    def vector(self) -> tuple[float, float]:
        return self.speed * math.cos(self.direction), self.speed * math.sin(self.direction)
