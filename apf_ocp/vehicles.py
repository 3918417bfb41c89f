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

from .fields import Wind

INF = math.inf


class Vehicle:
    """Interface shared by all vehicles (see the module docstring)."""

    kind: str = ""
    states: tuple = ()
    controls: tuple = ()
    #: (name in results, factor from model units, unit) per control
    control_report: tuple = ()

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

    def ground_velocity(self, state, control, current, wind: Wind | None):
        """Ground velocity (dx/dt, dy/dt) [m/s]."""
        xdot = self.dynamics(state, control, current, wind)
        return xdot[0], xdot[1]

    def report_controls(self, control_rows) -> dict:
        """Controls (rows of model units) -> {result name: list} with results' units."""
        out = {}
        for index, (name, factor, _unit) in enumerate(self.control_report):
            out[name] = [float(row[index]) * factor for row in control_rows]
        return out

    def to_dict(self) -> dict:
        raise NotImplementedError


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

    def to_dict(self):
        return {"type": self.kind, "accel_max": self.accel_max}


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

    def to_dict(self):
        return {"type": self.kind, "drag_max": self.drag_max,
                "sail_half_range_deg": self.sail_half_range_deg}


@dataclass(frozen=True)
class KinematicSailboat(Vehicle):
    """First-order sailboat of Eq. 3.7: velocity = current + W cos(theta - beta) Psi."""
    sail_half_range_deg: float = 90.0
    kind = "sailboat_kinematic"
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

    def to_dict(self):
        return {"type": self.kind, "sail_half_range_deg": self.sail_half_range_deg}


@dataclass(frozen=True)
class HeadingBoat(Vehicle):
    """Constant speed through the water, heading control (Zermelo's navigation problem).

    dx/dt = U + speed cos(heading), dy/dt = V + speed sin(heading); heading [rad].
    """
    speed: float = 1.0
    kind = "heading_boat"
    states = ("x", "y")
    controls = ("heading",)
    control_report = (("heading_deg", 180.0 / math.pi, "deg"),)

    def control_bounds(self, wind):
        return [-INF], [INF]

    def dynamics(self, state, control, current, wind):
        u, v = current
        return ca.vertcat(u + self.speed * ca.cos(control[0]), v + self.speed * ca.sin(control[0]))

    def to_dict(self):
        return {"type": self.kind, "speed": self.speed}


VEHICLE_TYPES = {cls.kind: cls for cls in (Motorboat, Sailboat, KinematicSailboat, HeadingBoat)}
