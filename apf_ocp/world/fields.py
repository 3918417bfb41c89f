"""Current fields and wind, written once as CasADi expressions.

Every field is a small frozen dataclass with ``velocity(x, y, t) -> (u, v)`` that
takes CasADi symbols (SX or MX) or floats and returns expressions; ``t`` is the
absolute time [s] from the start of the mission (the analytic profiles of the
thesis ignore it).  The compiled model (:mod:`apf_ocp.model`) turns them into
:class:`casadi.Function` objects; nothing else evaluates a field.  Units:
positions in m, velocities in m/s, time in s.
"""
from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca

from ..checks import number
from ..errors import ScenarioError
from .expressions import parse_expression


class Field:
    """Base class: a 2-D velocity field ``(x, y, t) -> (u, v)``."""

    def velocity(self, x, y, t):  # pragma: no cover - interface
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

    def velocity(self, x, y, t):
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

    def velocity(self, x, y, t):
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

    def velocity(self, x, y, t):
        return self.u + 0.0 * y, self.v + 0.0 * x


@dataclass(frozen=True)
class LinearShear(Field):
    """Linear shear along +x: U = u0 + rate * y  [u0 in m/s, rate in 1/s]."""
    u0: float = 0.0
    rate: float = 0.0

    def __post_init__(self):
        number(self.u0, "stream.u0")
        number(self.rate, "stream.rate")

    def velocity(self, x, y, t):
        return self.u0 + self.rate * y, 0.0 * x


@dataclass(frozen=True, eq=False)
class UserField(Field):
    """A user's Python callable ``(x, y) -> (u, v)`` or ``(x, y, t) -> (u, v)`` of
    CasADi symbols (t [s] is the time from the start of the mission).

    The callable is traced once into symbolic expressions when the model is
    compiled, so no Python runs at evaluation time and the field can be
    code-generated.  It must use CasADi operations (``casadi.sin``, ...),
    not NumPy or ``math`` on its arguments.
    """
    function: Callable
    label: str = "user"

    def velocity(self, x, y, t):
        try:
            out = self.function(x, y, t) if takes_time(self.function) else self.function(x, y)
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
    """A current given as two expression strings of x, y [m] and t [s] (safe parser, no eval).

    The strings are parsed when the field is made, so a bad one is a
    ScenarioError (key ``stream.u`` / ``stream.v``) before anything runs."""
    u: str = "0"
    v: str = "0"

    def __post_init__(self):
        self.velocity(ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("t"))

    def velocity(self, x, y, t):
        names = {"x": x, "y": y, "t": t}
        return (parse_expression(self.u, names, "stream.u"),
                parse_expression(self.v, names, "stream.v"))


@dataclass(frozen=True)
class SumField(Field):
    """The sum of several fields, Eq. 3.3-3.4 (stream plus sandbars)."""
    parts: tuple = field(default_factory=tuple)

    def velocity(self, x, y, t):
        u, v = 0.0 * x, 0.0 * y
        for part in self.parts:
            du, dv = part.velocity(x, y, t)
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

    def velocity(self, x, y, t):
        u, v = self.base.velocity(x, y, t)
        return self.scale * u, self.scale * v


def takes_time(function) -> bool:
    """Whether a user's callable takes a third argument, the time t: three parameters
    without defaults."""
    try:
        params = inspect.signature(function).parameters.values()
    except (TypeError, ValueError):  # a builtin without a signature: (x, y)
        return False
    required = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
                and p.default is p.empty]  # (x, y, u_max=2.0) is steady; so is f(*args), e.g. a casadi.Function
    return len(required) >= 3


@dataclass(frozen=True)
class LocalWind:
    """The wind at one place and time: ``speed`` W [m/s] and ``direction`` beta [rad]
    (numbers or CasADi expressions), what a vehicle's dynamics see."""
    speed: object
    direction: object


@dataclass(frozen=True)
class Wind:
    """Wind of ``speed`` W [m/s] blowing to direction beta, Eq. 3.5.

    ``direction_deg`` is counter-clockwise from +x (the direction the wind blows to).
    These two numbers are the steady wind of the thesis, and the *reference* wind of a
    varying one: the sail's range is centred on it and the guesses use it.  The wind
    varies when ``speed_expr`` / ``direction_expr`` (expression strings of x [m], y [m]
    and t [s]; the direction in degrees) or ``field`` (the air's velocity (u, v), e.g.
    a :class:`~apf_ocp.world.gridded.GridField` read from ``[wind] data``) are given; then
    :meth:`at` gives the local wind the dynamics use.
    """
    speed: float = 0.0
    direction_deg: float = 0.0
    speed_expr: str = ""
    direction_expr: str = ""
    field: Field | None = None

    def __post_init__(self):
        number(self.speed, "wind.speed", nonnegative=True)
        number(self.direction_deg, "wind.direction_deg")
        if self.field is not None and (self.speed_expr or self.direction_expr):
            raise ScenarioError("give the wind as data or as expressions, not both", "wind.data")
        if self.field is not None and not isinstance(self.field, Field):
            raise ScenarioError("must be a field from apf_ocp.world.fields (the air's velocity)", "wind.field")
        s = ca.SX.sym("s")
        self.at(s, s, s)  # parse now: a bad expression is a ScenarioError naming its key

    @property
    def direction(self) -> float:
        """beta in radians."""
        return math.radians(self.direction_deg)

    @property
    def varies(self) -> bool:
        """Whether the wind is given as expressions or data (it may then vary in space and time)."""
        return bool(self.speed_expr or self.direction_expr or self.field is not None)

    def vector(self) -> tuple[float, float]:
        return self.speed * math.cos(self.direction), self.speed * math.sin(self.direction)

    def steady(self) -> "Wind":
        """The reference wind alone (steady and uniform)."""
        return Wind(self.speed, self.direction_deg) if self.varies else self

    def at(self, x, y, t) -> LocalWind:
        """The wind at (x, y) [m] and time t [s] (CasADi expressions)."""
        if self.field is not None:
            u, v = self.field.velocity(x, y, t)
            return LocalWind(ca.sqrt(u * u + v * v), ca.atan2(v, u))
        names = {"x": x, "y": y, "t": t}
        speed = parse_expression(self.speed_expr, names, "wind.speed_expr") if self.speed_expr else self.speed
        direction = (parse_expression(self.direction_expr, names, "wind.direction_expr") * (math.pi / 180.0)
                     if self.direction_expr else self.direction)
        return LocalWind(speed, direction)
