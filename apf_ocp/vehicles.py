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

from .checks import _number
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

    def relaxation(self, wind: Wind | None) -> "Relaxation | None":
        """A convex relaxation of the control set, when the vehicle has one (see
        :class:`Relaxation`); ``None`` when its control set is convex already."""
        return None


@dataclass(frozen=True)
class Relaxation:
    """A vehicle's control set, convexified: the same dynamics written in an
    *effect* variable (the wind's push, the velocity through the water) that
    enters linearly, with its nonconvex set (a circle) replaced by the disk it
    bounds.  For minimum time the relaxed optimum lies on the circle, so the
    relaxation is exact; its value is that it has far fewer local optima, so
    it is the default way into the original problem (see apf_ocp.ocp).

    ``controls`` names the relaxed controls, ``lbu``/``ubu`` box them,
    ``path(w)`` gives g(w) <= 0, ``dynamics(state, w, current)`` the state
    derivative, and ``to_controls(rows)`` maps relaxed rows back to the vehicle's
    controls.
    """
    controls: tuple
    lbu: tuple
    ubu: tuple
    center: tuple
    radius: float
    dynamics: object
    to_controls: object

    def path(self, w):
        return [(w[0] - self.center[0]) ** 2 + (w[1] - self.center[1]) ** 2 - self.radius ** 2]


def _push_circle(wind: Wind):
    """The wind's push W cos(theta - beta) (cos theta, sin theta) over theta in
    [beta - 90, beta + 90] deg is the circle of radius W/2 about (W/2)(cos beta,
    sin beta), met once, at polar angle 2 theta - beta (Eq. 3.7, A.1)."""
    beta = wind.direction
    center = (0.5 * wind.speed * math.cos(beta), 0.5 * wind.speed * math.sin(beta))

    def sail_angle(push_x, push_y):
        import numpy as np
        phi = np.arctan2(push_y - center[1], push_x - center[0])
        phi = beta + np.remainder(phi - beta + math.pi, 2 * math.pi) - math.pi
        return 0.5 * (phi + beta)
    return center, 0.5 * wind.speed, sail_angle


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

    def to_dict(self):
        return {"type": self.kind, "drag_max": self.drag_max,
                "sail_half_range_deg": self.sail_half_range_deg}

    def relaxation(self, wind):
        if wind is None or wind.speed <= 0 or self.sail_half_range_deg != 90.0:
            return None  # only the full half circle of sail angles is a whole circle of pushes
        center, radius, sail_angle = _push_circle(wind)
        W = wind.speed

        def dynamics(state, w, current):
            return ca.vertcat(current[0] + state[2], current[1] + state[3], w[0], w[1] - w[2])

        def to_controls(rows):
            import numpy as np
            rows = np.atleast_2d(rows)
            return np.column_stack([sail_angle(rows[:, 0], rows[:, 1]), rows[:, 2]])
        return Relaxation(("push_x", "push_y", "drag_y"), (-W, -W, 0.0), (W, W, self.drag_max),
                          center, radius, dynamics, to_controls)


@dataclass(frozen=True)
class KinematicSailboat(Vehicle):
    """First-order sailboat of Eq. 3.7: velocity = current + W cos(theta - beta) Psi."""
    sail_half_range_deg: float = 90.0
    kind = "sailboat_kinematic"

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

    def to_dict(self):
        return {"type": self.kind, "sail_half_range_deg": self.sail_half_range_deg}

    def relaxation(self, wind):
        if wind is None or wind.speed <= 0 or self.sail_half_range_deg != 90.0:
            return None
        center, radius, sail_angle = _push_circle(wind)
        W = wind.speed

        def dynamics(state, w, current):
            return ca.vertcat(current[0] + w[0], current[1] + w[1])

        def to_controls(rows):
            import numpy as np
            rows = np.atleast_2d(rows)
            return sail_angle(rows[:, 0], rows[:, 1])[:, None]
        return Relaxation(("push_x", "push_y"), (-W, -W), (W, W), center, radius, dynamics, to_controls)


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

    def to_dict(self):
        return {"type": self.kind, "speed": self.speed}

    def relaxation(self, wind):
        V = self.speed

        def dynamics(state, w, current):
            return ca.vertcat(current[0] + w[0], current[1] + w[1])

        def to_controls(rows):
            import numpy as np
            rows = np.atleast_2d(rows)
            return np.arctan2(rows[:, 1], rows[:, 0])[:, None]
        return Relaxation(("velocity_x", "velocity_y"), (-V, -V), (V, V), (0.0, 0.0), V, dynamics, to_controls)


VEHICLE_TYPES = {cls.kind: cls for cls in (Motorboat, Sailboat, KinematicSailboat, HeadingBoat)}
