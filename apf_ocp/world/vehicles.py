"""Vehicles: states, controls, bounds and continuous dynamics as CasADi expressions.

Each vehicle's ``dynamics(state, control, current, wind)`` returns the state
derivative for a current ``(u, v)`` at the vehicle's position.  States always
start with the position ``x, y`` [m]; dynamic vehicles carry their velocity
through the water ``vx, vy`` [m/s] (the thesis's u_sw, v_sw), so the ground
velocity is that plus the current.  Angles are radians inside the model; the
results report them in degrees.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..checks import number as _number
from ..errors import ScenarioError
from .fields import Wind
from .relaxation import Relaxation, line_exits, push_circle

INF = math.inf
#: the weakest wind [m/s] a sailboat's OCP is planned in (a millimetre a second moves no boat)
MIN_SAIL_WIND = 1e-3


class Vehicle:
    """Interface shared by all vehicles (see the module docstring)."""

    kind: str = ""
    states: tuple = ()
    controls: tuple = ()
    #: (name in results, factor from model units, unit) per control
    control_report: tuple = ()

    #: driven by the wind through a sail
    sails: bool = False

    @property
    def has_velocity_state(self) -> bool:
        return len(self.states) == 4

    def control_bounds(self, wind: Wind | None) -> tuple[list, list]:
        """Box bounds (lower, upper) on the controls, in model units."""
        raise NotImplementedError

    def path_constraints(self, control) -> list:
        """Extra inequality constraints g(u) <= 0 (e.g. a thrust norm)."""
        return []

    def dynamics(self, state, control, current, wind: Wind | None):
        raise NotImplementedError

    def report_controls(self, control_rows) -> dict:
        """Controls (rows of model units) -> {result name: list} with results' units."""
        out = {}
        for index, (name, factor, _unit) in enumerate(self.control_report):
            out[name] = [float(row[index]) * factor for row in control_rows]
        return out

    def relaxation(self, wind: Wind | None) -> "Relaxation | None":
        """A convex relaxation of the control set, when the vehicle has one (see
        :class:`Relaxation`); ``None`` when its control set is convex already."""
        return None

    @property
    def accel_limit(self) -> float:
        """The bound on the thrust norm |a| [m/s^2] (inf: none, or not thrust-driven)."""
        return INF

    def apply_limits(self, control, wind: Wind | None) -> tuple[np.ndarray, float]:
        """What the vehicle does with a commanded control: (the applied control, the
        ratio commanded/available, 1 when within limits); see :meth:`limits`, which
        this evaluates (the same Function is the plant's in generated C)."""
        key = "_limits_function"
        cache = self.__dict__.setdefault(key, {})
        if wind not in cache:
            u = ca.SX.sym("command", len(self.controls))
            cache[wind] = ca.Function("plant_limits", [u], list(self.limits(u, wind)), ["command"],
                                      ["u", "ratio"])
        u, ratio = cache[wind](np.asarray(control, float))
        return np.asarray(u).ravel(), float(ratio)

    def limits(self, command, wind: Wind | None):
        """(applied control, ratio) as CasADi expressions of the command: box bounds
        clip each control; the ratio is the largest |u - middle| / half-range of a
        bounded control (1 on a bound, above 1 beyond it).  A NaN command stays NaN."""
        lbu, ubu = (np.asarray(b, float) for b in self.control_bounds(wind))
        parts, ratio = [], ca.SX(0.0)
        for i in range(len(self.controls)):
            c = command[i]
            parts.append(ca.if_else(c < lbu[i], lbu[i], ca.if_else(c > ubu[i], ubu[i], c)))
            if np.isfinite(lbu[i]) and np.isfinite(ubu[i]) and ubu[i] > lbu[i]:
                mid, half = 0.5 * (lbu[i] + ubu[i]), 0.5 * (ubu[i] - lbu[i])
                ratio = ca.fmax(ratio, ca.fabs(c - mid) / half)
        return ca.vertcat(*parts), ratio

    def check_plannable(self, source=None, wind: Wind | None = None) -> None:
        """Raise :class:`ScenarioError` when the minimum-time OCP is not defined for
        this vehicle as configured (a sailboat needs a wind it can sail with: below
        ``MIN_SAIL_WIND`` the NLP is degenerate, and fatrop was seen never to return)."""
        if self.sails and (wind is None or wind.speed < MIN_SAIL_WIND):
            speed = 0.0 if wind is None else wind.speed
            raise ScenarioError(f"a sailboat's minimum-time OCP needs wind: wind.speed = {speed:g} m/s is below "
                                f"{MIN_SAIL_WIND:g} m/s, too little to sail with", "wind.speed", source)

    def time_guess(self, distance: float, wind: Wind | None) -> float:
        """A rough transit time [s] over ``distance`` [m], to start the OCP from."""
        if wind is not None and 0.5 * wind.speed > 0:
            return min(2.0 * math.sqrt(distance / (0.5 * wind.speed)), 1e6)  # half the wind's push, rest to rest
        return max(distance, 1.0)

    def guess_control(self, wind: Wind | None, heading: float) -> list:
        """A neutral control for straight-line initial guesses (``heading`` [rad]
        points from start to goal): the middle of finite bounds, else 0."""
        lbu, ubu = self.control_bounds(wind)
        return [0.5 * (lo + hi) if math.isfinite(lo) and math.isfinite(hi) else 0.0 for lo, hi in zip(lbu, ubu)]

    def guess_variant(self, control, k: int, wind: Wind | None) -> tuple[list, str]:
        """The k-th start's control of a multi-start and its label (default: unchanged)."""
        return list(control), ""

    def braking_accel(self, direction, relaxation=None):
        """The best deceleration [m/s^2] along the unit vector ``direction`` (CasADi)."""
        raise NotImplementedError(f"{self.kind} has no braking bound")

    def line_accel(self, direction, relaxation=None, floor: float = 0.02):
        """(a+, a-) [m/s^2]: the largest acceleration and deceleration along the unit
        vector ``direction`` with none across it, i.e. on a straight line (CasADi); where
        the set allows less, ``floor`` of its size."""
        raise NotImplementedError(f"{self.kind} has no straight-line bound")


def _spread_sail(vehicle, control, k, wind):
    """The k-th multi-start's sail angle, spread over the sail's range."""
    fractions = (0.15, 0.5, 0.85, 0.3, 0.7)
    lo, hi = vehicle.control_bounds(wind)
    control = list(control)
    control[0] = lo[0] + fractions[k % len(fractions)] * (hi[0] - lo[0])
    return control


def _wind_terms(wind: Wind | None, sail_angle):
    """Wind push along the sail, W cos(theta - beta)  (Eq. 3.7, A.1)."""
    if wind is None:
        return 0.0 * sail_angle
    return wind.speed * ca.cos(sail_angle - wind.direction)


@dataclass(frozen=True)
class Motorboat(Vehicle):
    """Point-mass boat with thrusters: dv/dt = a, |a| <= accel_max (Section 3.2).

    States x, y, vx, vy (velocity through the water); controls accel_x, accel_y
    [m/s^2].  ``accel_max`` is the thrust saturation; ``inf`` means unlimited.
    The thesis's Delta-v per APF step is accel * dt.
    """
    accel_max: float = INF
    kind = "motorboat"

    def __post_init__(self):
        _number(self.accel_max, "vehicle.accel_max", positive=True, allow_inf=True)
    states = ("x", "y", "vx", "vy")
    controls = ("accel_x", "accel_y")
    control_report = (("accel_x", 1.0, "m/s^2"), ("accel_y", 1.0, "m/s^2"))

    def control_bounds(self, wind):
        a = self.accel_max
        return [-a, -a], [a, a]

    def path_constraints(self, control):
        if math.isinf(self.accel_max):
            return []
        return [control[0] ** 2 + control[1] ** 2 - self.accel_max ** 2]

    def dynamics(self, state, control, current, wind):
        u, v = current
        return ca.vertcat(u + state[2], v + state[3], control[0], control[1])

    @property
    def accel_limit(self):
        return self.accel_max

    def limits(self, command, wind):
        """The thrust saturates at accel_max in norm (its direction is kept)."""
        a = command[:2]
        if not math.isfinite(self.accel_max):
            return a, ca.SX(0.0)
        norm = ca.sqrt(a[0] ** 2 + a[1] ** 2)
        return ca.if_else(norm <= self.accel_max, a, a * (self.accel_max / norm)), norm / self.accel_max

    def check_plannable(self, source=None, wind=None):
        if not math.isfinite(self.accel_max):
            raise ScenarioError("the minimum-time OCP needs bounded thrust: set vehicle.accel_max",
                                "vehicle.accel_max", source)

    def time_guess(self, distance, wind):
        return 2.0 * math.sqrt(distance / self.accel_max) * 1.1  # bang-bang rest to rest, plus margin

    def guess_control(self, wind, heading):
        return [0.0, 0.0]

    def braking_accel(self, direction, relaxation=None):
        return self.accel_max if math.isfinite(self.accel_max) else 1e6

    def line_accel(self, direction, relaxation=None, floor: float = 0.02):
        a = self.braking_accel(direction)
        return a, a


@dataclass(frozen=True)
class Sailboat(Vehicle):
    """The Appendix A sailboat: wind accelerates the boat along its sail.

    dvx/dt = W cos(theta - beta) cos(theta),
    dvy/dt = W cos(theta - beta) sin(theta) - D_y      (Eq. A.1, A.3, A.5)
    dx/dt = U(x, y) + vx, dy/dt = V(x, y) + vy         (Eq. A.8)

    Controls: sail angle theta [rad] in [beta - half_range, beta + half_range]
    (the Listings use +-90 deg, so the wind always pushes), and the drag
    D_y [m/s^2] in [0, drag_max].
    """
    drag_max: float = 2.0
    sail_half_range_deg: float = 90.0
    kind = "sailboat"
    sails = True

    def __post_init__(self):
        _number(self.drag_max, "vehicle.drag_max", nonnegative=True)
        _number(self.sail_half_range_deg, "vehicle.sail_half_range_deg", positive=True, hi=180.0)
    states = ("x", "y", "vx", "vy")
    controls = ("sail_angle", "drag_y")
    control_report = (("sail_angle_deg", 180.0 / math.pi, "deg"), ("drag_y", 1.0, "m/s^2"))

    def sail_bounds(self, wind):
        beta = wind.direction if wind is not None else 0.0
        half = math.radians(self.sail_half_range_deg)
        return beta - half, beta + half

    def control_bounds(self, wind):
        lo, hi = self.sail_bounds(wind)
        return [lo, 0.0], [hi, self.drag_max]

    def dynamics(self, state, control, current, wind):
        u, v = current
        push = _wind_terms(wind, control[0])
        return ca.vertcat(u + state[2], v + state[3],
                          push * ca.cos(control[0]),
                          push * ca.sin(control[0]) - control[1])

    def guess_control(self, wind, heading):
        control = super().guess_control(wind, heading)
        control[1] = 0.0  # no drag
        return control

    def guess_variant(self, control, k, wind):
        control = _spread_sail(self, control, k, wind)
        control[1] = self.drag_max if k % 2 == 0 else 0.0
        return control, f" sail={math.degrees(control[0]):.0f}deg"

    def limits(self, command, wind):
        """A sail angle outside the range is turned by whole half-turns first: the
        push W cos(theta - beta)(cos theta, sin theta) is the same at theta + pi, so
        the sail is set the same way (Listing B.2 leaves the angle unbounded)."""
        lo, hi = self.sail_bounds(wind)
        beta = 0.5 * (lo + hi)
        angle = command[0]
        inside = ca.logic_and(angle >= lo, angle <= hi)
        turned = ca.if_else(inside, angle, beta + ca.remainder(angle - beta, math.pi))
        return super().limits(ca.vertcat(turned, command[1:]), wind)

    def braking_accel(self, direction, relaxation=None):
        # max over the push disk of -w.e is R - c.e; the drag adds D_max along -y
        c = ca.DM(relaxation.center)
        return relaxation.radius - ca.dot(c, direction) + self.drag_max * ca.fmax(0, direction[1])

    def line_accel(self, direction, relaxation=None, floor: float = 0.02):
        return line_exits(relaxation.center, relaxation.radius, self.drag_max, direction, floor=floor)

    def relaxation(self, wind):
        if wind is None or wind.speed <= 0 or self.sail_half_range_deg != 90.0 or wind.varies:
            return None  # only the full half circle of sail angles is a whole circle of pushes (and a steady wind one circle)
        center, radius, sail_angle = push_circle(wind)
        W = wind.speed

        def dynamics(state, w, current):
            return ca.vertcat(current[0] + state[2], current[1] + state[3], w[0], w[1] - w[2])

        def control_map(w):
            return ca.vertcat(sail_angle(w[0], w[1]), w[2])

        def effect_map(u):
            push = _wind_terms(wind, u[0])
            return ca.vertcat(push * ca.cos(u[0]), push * ca.sin(u[0]), u[1])
        return Relaxation(("push_x", "push_y", "drag_y"), (-W, -W, 0.0), (W, W, self.drag_max),
                          center, radius, dynamics, control_map, effect_map)


@dataclass(frozen=True)
class KinematicSailboat(Vehicle):
    """First-order sailboat of Eq. 3.7: velocity = current + W cos(theta - beta) Psi."""
    sail_half_range_deg: float = 90.0
    kind = "sailboat_kinematic"
    sails = True

    def __post_init__(self):
        _number(self.sail_half_range_deg, "vehicle.sail_half_range_deg", positive=True, hi=180.0)
    states = ("x", "y")
    controls = ("sail_angle",)
    control_report = (("sail_angle_deg", 180.0 / math.pi, "deg"),)

    def control_bounds(self, wind):
        beta = wind.direction if wind is not None else 0.0
        half = math.radians(self.sail_half_range_deg)
        return [beta - half], [beta + half]

    def dynamics(self, state, control, current, wind):
        u, v = current
        push = _wind_terms(wind, control[0])
        return ca.vertcat(u + push * ca.cos(control[0]), v + push * ca.sin(control[0]))

    def guess_variant(self, control, k, wind):
        control = _spread_sail(self, control, k, wind)
        return control, f" sail={math.degrees(control[0]):.0f}deg"

    def relaxation(self, wind):
        if wind is None or wind.speed <= 0 or self.sail_half_range_deg != 90.0 or wind.varies:
            return None
        center, radius, sail_angle = push_circle(wind)
        W = wind.speed

        def dynamics(state, w, current):
            return ca.vertcat(current[0] + w[0], current[1] + w[1])

        def control_map(w):
            return sail_angle(w[0], w[1])

        def effect_map(u):
            push = _wind_terms(wind, u[0])
            return ca.vertcat(push * ca.cos(u[0]), push * ca.sin(u[0]))
        return Relaxation(("push_x", "push_y"), (-W, -W), (W, W), center, radius, dynamics, control_map,
                          effect_map)


@dataclass(frozen=True)
class HeadingBoat(Vehicle):
    """Constant speed through the water, heading control (Zermelo's navigation problem).

    dx/dt = U + speed cos(heading), dy/dt = V + speed sin(heading); heading [rad].
    """
    speed: float = 1.0
    kind = "heading_boat"

    def __post_init__(self):
        _number(self.speed, "vehicle.speed", positive=True)
    states = ("x", "y")
    controls = ("heading",)
    control_report = (("heading_deg", 180.0 / math.pi, "deg"),)

    def control_bounds(self, wind):
        return [-INF], [INF]

    def dynamics(self, state, control, current, wind):
        u, v = current
        return ca.vertcat(u + self.speed * ca.cos(control[0]), v + self.speed * ca.sin(control[0]))

    def time_guess(self, distance, wind):
        return distance / self.speed

    def guess_control(self, wind, heading):
        return [heading]  # head for the goal

    def relaxation(self, wind):
        V = self.speed

        def dynamics(state, w, current):
            return ca.vertcat(current[0] + w[0], current[1] + w[1])

        def control_map(w):
            return ca.atan2(w[1], w[0])

        def effect_map(u):
            return ca.vertcat(V * ca.cos(u[0]), V * ca.sin(u[0]))
        return Relaxation(("velocity_x", "velocity_y"), (-V, -V), (V, V), (0.0, 0.0), V, dynamics, control_map,
                          effect_map)


VEHICLE_TYPES = {cls.kind: cls for cls in (Motorboat, Sailboat, KinematicSailboat, HeadingBoat)}
