"""What the time-to-go field reads from a scenario (by duck typing): the speed through the
water its boat is taken to keep (:func:`sustained_speed`), the current the guidance believes
(:func:`current_in_time`, :func:`believed_current`) and the guidance obstacles' running cost
(:func:`obstacle_cost`).  :mod:`apf_ocp.zermelo.field` re-exports them.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from ..world.fields import ScaledField
from ..world.vehicles import HeadingBoat, Motorboat, Sailboat


def sustained_speed(scenario):
    """(V, V(heading) or None): the speed through the water [m/s] the field assumes.

    - the heading boat: its own speed;
    - the motorboat: the mean speed of a rest-to-rest bang-bang crossing of the
      start-goal distance d at full thrust a, sqrt(a d) / 2;
    - the sailboat: the same with a(heading) its best acceleration along the heading,
      from the push circle (radius R = W/2 about c = W/2 (cos beta, sin beta)) and the
      drag D along -y: R + c . e + D max(0, -e_y); V is then its value from the start
      towards the goal.
    Approximations (these boats have no speed bound): docs/time_to_go.md measures them."""
    vehicle = scenario.vehicle
    d = math.hypot(scenario.goal[0] - scenario.start[0], scenario.goal[1] - scenario.start[1])
    if isinstance(vehicle, HeadingBoat):
        return float(vehicle.speed), None
    if isinstance(vehicle, Motorboat) and math.isfinite(vehicle.accel_max):
        return 0.5 * math.sqrt(vehicle.accel_max * d), None
    if isinstance(vehicle, Sailboat) and scenario.wind is not None and scenario.wind.varies:
        raise ScenarioError("the time-to-go field assumes a steady, uniform wind; this one varies", "wind",
                            scenario.source)
    if isinstance(vehicle, Sailboat) and scenario.wind is not None and scenario.wind.speed > 0:
        W, beta, D = scenario.wind.speed, scenario.wind.direction, vehicle.drag_max

        def speed(theta):
            theta = np.asarray(theta, float)
            accel = 0.5 * W * (1.0 + np.cos(theta - beta)) + D * np.maximum(0.0, -np.sin(theta))
            return 0.5 * np.sqrt(np.maximum(accel, 0.0) * d)
        heading = math.atan2(scenario.goal[1] - scenario.start[1], scenario.goal[0] - scenario.start[0])
        return float(speed(heading)), speed
    raise ScenarioError("the time-to-go field covers the heading boat, the motorboat with bounded thrust and the "
                        f"sailboat in wind, not this {vehicle.kind}", "vehicle.type", scenario.source)


def current_in_time(scenario, knowledge_scale: float = 1.0) -> tuple[ca.Function, bool]:
    """(r, t -> (u, v), whether it depends on t): the guidance's model of the current (the
    planner's field, scaled)."""
    base = scenario.planner_current if scenario.planner_current is not None else scenario.current
    field_ = base if knowledge_scale == 1.0 else ScaledField(base, knowledge_scale)
    r, t = ca.SX.sym("r", 2), ca.SX.sym("t")
    uv = ca.vertcat(*field_.velocity(r[0], r[1], t))
    return ca.Function("current", [r, t], [uv], ["r", "t"], ["uv"]), bool(ca.depends_on(uv, t))


def believed_current(scenario, knowledge_scale: float = 1.0) -> ca.Function:
    """r -> (u, v): the guidance's model of a steady current (:func:`current_in_time`); a
    current that changes in time is refused (bad input)."""
    current, varies = current_in_time(scenario, knowledge_scale)
    if varies:
        raise ScenarioError("this use of the time-to-go field needs a steady current; this one changes in time",
                            current_key(scenario), scenario.source)
    r = ca.SX.sym("r", 2)
    return ca.Function("current", [r], [current(r, 0.0)], ["r"], ["uv"])


def current_key(scenario) -> str:
    return "planner.stream" if scenario.planner_current is not None else "stream"


def obstacle_cost(scenario, X, Y) -> np.ndarray | None:
    """The running cost 1 + sum of the guidance obstacles' potentials at the nodes (None
    without obstacles): with it T is the least integral of (1 + phi_obstacles) dt, a
    value function, so the obstacles shape it without making local minima."""
    if not scenario.obstacles:
        return None
    r, goal = ca.SX.sym("r", 2), ca.DM(scenario.goal)
    phi = sum(o.value(r, goal) for o in scenario.obstacles)
    f = ca.Function("phi_obstacles", [r], [phi]).map(X.size)
    values = np.asarray(f(np.vstack([X.ravel(), Y.ravel()]))).reshape(X.shape)
    return 1.0 + np.clip(np.nan_to_num(values, nan=1e6, posinf=1e6), 0.0, 1e6)
