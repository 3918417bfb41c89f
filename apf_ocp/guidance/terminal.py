"""The RH NLP's cost-to-go at the horizon's end (``hybrid.terminal``), the sound
formulation's, and the constraints that come with it.

- "apf": phi_a(r) + rho/2 |r' - v_des|^2, v_des along -grad phi at a speed the
  vehicle can still brake from, sqrt(2 eta a_brake d) (Eq. 4.1 + velocity).
- "time_to_go" (motorboat, sailboat): the time the vehicle still needs from the horizon's
  end, from the time-to-go field T and the state's velocity, so that the NLP minimises the
  whole time to the goal (a receding horizon with a value-function terminal cost):

  * d = V T(r, t_N), the distance T stands for [m] (exactly |r - g| in still water), T
    read at the horizon's end time t_N (the field ignores t in a steady current);
  * s = -V grad T . r', the speed at which that distance closes [m/s];
  * a+, a-: the best acceleration and deceleration along the field's heading n on a straight
    line (``Vehicle.line_accel``: the thrust for the motorboat, the exits of the push
    capsule for the sailboat);
  * t_line: the bang-bang time to come to rest at distance d closing at s, accelerating
    at a+ and braking at a- (:func:`double_integrator_time`; exact while s^2 <= 2 a- d);
  * t_side = (1 + sqrt 2) |v_perp| / min(a+, a-), the time to null and undo the water
    velocity across n, and the cost sqrt(t_line^2 + t_side^2);
  * near the goal (within GOAL_BLEND field cells) d, s and n blend into the straight line
    to the goal, where the field's gradient is undefined, smoothed at the goal itself;
  * terminal constraints, at TIME_TO_GO_BRAKE of each deceleration: the state at the
    horizon's end can still stop before the goal on the line (s |s| <= 2 a- d), against its
    velocity near it, and before either bank; a vehicle slow to stop (:func:`slow_to_stop`) can
    still stop or steer past each island, and a motorboat slow to stop bounds its whole speed by d
    instead of s.  Each row is scaled to (-1, 1) (:func:`stop_row`).

  V is the field's speed, TERMINAL_SPEED_FACTOR of a rest-to-rest crossing's peak speed
  (:func:`terminal_speed`).  The end game is the capture OCP (capture.py).
  docs/time_to_go.md has the measurements behind the constants.
"""
from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from ..zermelo.field import cached_time_to_go
from ..world.vehicles import Motorboat, Sailboat

#: the time-to-go terminal's braking, as a fraction of the vehicle's (measured on the Table 3.4
#: motorboat: 0.85 arrives too fast at U_max = 10, 0.75 costs 1% of t_f)
TIME_TO_GO_BRAKE = 0.8
#: the field's speed for the terminal, times sqrt(a D) (measured: 0.5 fails at U_max = 5 and 10;
#: 2/3, the crossing's mean speed over distance, gives t_f/OCP 1.037 at U_max = 10, 0.75 gives 1.029)
TERMINAL_SPEED_FACTOR = 0.75
#: the radius, in field cells, of the blend into the straight line near the goal
GOAL_BLEND = 3.0
#: the distance to the goal is sqrt(|g - r|^2 + (GOAL_SMOOTHING cells)^2): the cost's square root
#: of it would otherwise have an infinite slope at the goal, where a plan that reaches it ends
GOAL_SMOOTHING = 0.1
#: a vehicle whose stopping time from the field's speed exceeds this many horizons is slow to stop
#: (:func:`slow_to_stop`): it gets the island rows, and a motorboat bounds its whole speed by the distance to go
SLOW_STOP_HORIZONS = 6.0
#: the lateral acceleration an island row's dodge may count on, as a fraction of the vehicle's: braking
#: for the goal along the field's heading at TIME_TO_GO_BRAKE (0.8) leaves sqrt(1 - 0.8^2) = 0.6 across it
ISLAND_DODGE = 0.6
#: every terminal row v|v| - R (R = 2 a d) is divided by v^2 + |R| + ROW_FLOOR [m^2/s^2] (:func:`stop_row`)
ROW_FLOOR = 1e-2
#: island and unreachable nodes are filled for the terminal's spline as T on the nearest reachable node
#: plus this many times the travel time at the field's speed (:func:`filled_field`)
FILL_SLOPE = 2.0


def braking_speed(scenario, model, r, rdot, goal, relaxation=None, t=0.0):
    """sqrt(2 eta a_eff d) (SX): the speed the vehicle can still brake from at distance d.

    a_brake is the vehicle's best deceleration along the goal direction e, net of
    the current's own acceleration along the path q = J_U r' (crossing a shear the
    ground velocity changes by itself): a_eff = sqrt(a^2 - |q_perp|^2) - q.e."""
    hyb = scenario.hybrid
    d = ca.sqrt(ca.sumsqr(r - goal) + 1e-4)
    e = (goal - r) / ca.sqrt(ca.sumsqr(goal - r) + 1e-6)
    q = ca.mtimes(ca.jacobian(model.planner_current(r, t), r), rdot)
    q_perp = q - ca.dot(q, e) * e
    a = scenario.vehicle.braking_accel(e, relaxation)
    a_eff = ca.fmax(ca.sqrt(ca.fmax(a ** 2 - ca.sumsqr(q_perp), 0) + 1e-12) - ca.dot(q, e), 0.25 * a)
    return ca.sqrt(2 * hyb.brake_margin * ca.fmax(a_eff, 1e-3) * d)


def desired_velocity(scenario, model, r, rdot, goal, relaxation=None, t=0.0):
    """v_des(r, r'): the APF direction at a speed the vehicle can brake from (SX)."""
    grad = model.grad_phi_goal(r, goal)
    ng = ca.sqrt(ca.sumsqr(grad) + 1e-12)
    speed = ca.fmin(scenario.hybrid.gain * ng, braking_speed(scenario, model, r, rdot, goal, relaxation, t))
    return -grad / ng * speed


def double_integrator_time(distance, closing, accel, brake=None):
    """The minimum time [s] to come to rest at ``distance`` d [m] ahead, closing at
    ``closing`` s [m/s], on a line: accelerate at ``accel`` a+ [m/s^2] to the peak speed
    v_p, then brake at ``brake`` a- (default a+), with
    v_p^2 = (2 d a+ a- + s^2 a-) / (a+ + a-) and t = (v_p - s) / a+ + v_p / a-; for
    a+ = a- = a that is (2 sqrt(a d + s^2/2) - s) / a.  Exact while s^2 <= 2 a- d or
    s <= 0; beyond, an under-estimate (the terminal constraints keep the NLP out of there)."""
    d = ca.fmax(distance, 0)
    if brake is None:
        return (2 * ca.sqrt(accel * d + closing ** 2 / 2 + 1e-9) - closing) / accel
    peak = ca.sqrt((2 * d * accel * brake + closing ** 2 * brake) / (accel + brake) + 1e-9)
    return (peak - closing) / accel + peak / brake


def terminal_speed(scenario) -> float:
    """V [m/s] of the time-to-go terminal's field: TERMINAL_SPEED_FACTOR of the peak speed
    sqrt(2 D a+ a- / (a+ + a-)) of a rest-to-rest crossing of the start-goal distance D
    (sqrt(a D) for the motorboat), a+ and a- along the start-goal line."""
    vehicle = scenario.vehicle
    relaxation = vehicle.relaxation(scenario.wind) if isinstance(vehicle, Sailboat) else None
    if not ((isinstance(vehicle, Motorboat) and math.isfinite(vehicle.accel_max))
            or (isinstance(vehicle, Sailboat) and relaxation is not None)):
        raise ScenarioError('hybrid.terminal = "time_to_go" (the default) covers the motorboat with bounded thrust and '
                            'the sailboat in a steady wind; set hybrid.terminal = "apf" for this vehicle',
                            "hybrid.terminal", scenario.source)
    (ax_, ay), (bx, by) = scenario.start, scenario.goal
    d = math.hypot(bx - ax_, by - ay)
    if d <= 0:
        raise ScenarioError("the time-to-go terminal needs a goal away from the start", "mission.goal", scenario.source)
    up, down = (float(a) for a in vehicle.line_accel(ca.DM([(bx - ax_) / d, (by - ay) / d]), relaxation, floor=0.0))
    if min(up, down) <= 1e-9:
        raise ScenarioError("the vehicle cannot both speed up and brake along the start-goal line: the time-to-go "
                            "terminal has no crossing speed", "hybrid.terminal", scenario.source)
    return TERMINAL_SPEED_FACTOR * math.sqrt(2 * d * up * down / (up + down))


def filled_field(field):
    """``field`` with its unreachable nodes (islands; ``inf``) filled for the terminal's spline: T of
    the nearest reachable node (4-neighbour steps) plus FILL_SLOPE times the travel time at the field's
    speed, so that T rises steadily into an island.  The field's own spline caps them at 1.5 times
    the largest time instead, a cliff that the cubic B-spline rings about for a few cells: next to
    the islands of tidal_strait.toml its gradient gave a closing speed of 13.4 m/s for a boat at
    9.1 m/s and headings 60 degrees apart 0.7 m apart, so the braking rows held nowhere there and
    the NLP was infeasible.  A field with no unreachable node is returned as it is."""
    values = np.asarray(field.values, float)
    if np.all(np.isfinite(values)):
        return field
    out = values.copy()
    rows = np.flatnonzero(np.any(~np.isfinite(values), axis=tuple(range(values.ndim - 2)) + (-1,)))
    cols = np.flatnonzero(np.any(~np.isfinite(values), axis=tuple(range(values.ndim - 1))))
    box = (..., slice(max(rows[0] - 1, 0), rows[-1] + 2), slice(max(cols[0] - 1, 0), cols[-1] + 2))
    T = out[box]  # the blocked nodes and their neighbours only (a view: filled in place below)
    blocked = ~np.isfinite(T)
    costs = (FILL_SLOPE * float(field.x[1] - field.x[0]) / field.speed,
             FILL_SLOPE * float(field.y[1] - field.y[0]) / field.speed)
    for _ in range(T.shape[-1] + T.shape[-2]):
        new = T.copy()
        for axis, cost in ((-1, costs[0]), (-2, costs[1])):
            for shift in (1, -1):
                moved = np.roll(T, shift, axis=axis) + cost
                edge = [slice(None)] * T.ndim
                edge[axis] = 0 if shift == 1 else -1  # np.roll wraps: the far edge is no neighbour
                moved[tuple(edge)] = np.inf
                new = np.where(blocked, np.minimum(new, moved), new)
        if np.array_equal(new, T):
            break
        T[...] = new
    return dataclasses.replace(field, values=out, _cache={})


def stopping_time(scenario) -> float:
    """V / a- [s]: the time to stop from the terminal field's speed V at the deceleration a- along the
    start-goal line."""
    vehicle = scenario.vehicle
    relaxation = vehicle.relaxation(scenario.wind) if vehicle.sails else None
    (ax_, ay), (bx, by) = scenario.start, scenario.goal
    d = math.hypot(bx - ax_, by - ay)
    brake = float(vehicle.line_accel(ca.DM([(bx - ax_) / d, (by - ay) / d]), relaxation, floor=0.0)[1])
    return terminal_speed(scenario) / brake


def slow_to_stop(scenario) -> bool:
    """True when :func:`stopping_time` exceeds SLOW_STOP_HORIZONS horizons: the horizon then sees too little
    of the way to stop (tidal_strait.toml's 0.4 m/s^2 motorboat: 11.9; the thesis motorboat 5.4, the Table 3.1
    sailboat 4.2, island.toml 5.4)."""
    return stopping_time(scenario) > SLOW_STOP_HORIZONS * scenario.hybrid.horizon


def stop_row(square, reach, scale=None):
    """(square - reach) / (scale + |reach| + ROW_FLOOR) (SX): a stopping condition square <= reach
    (v|v| <= 2 a d, [m^2/s^2]) scaled into (-1, 1), ``scale`` >= |square| (default |square|).  It is
    <= 0 exactly where square <= reach, and at the boundary its gradient is the unscaled row's over a
    positive factor, so the feasible set and a linearisation at the boundary are those of the unscaled
    row.  Unscaled, the rows reached 1e5 with Jacobian entries of 1e6 off a field's cliff (a current
    faster than the boat), where fatrop 1.1.8's inertia correction never ended (tests/test_fuzz_files.py)."""
    scale = ca.fabs(square) if scale is None else scale
    return (square - reach) / (scale + ca.fabs(reach) + ROW_FLOOR)


class TimeToGoTerms:
    """The terminal state's distance, closing speed and heading from the field (SX).  The
    cost and the constraints share one instance, so the NLP evaluates the field once."""

    def __init__(self, scenario, planner, relaxation):
        hyb = scenario.hybrid
        self.scenario, self.planner, self.relaxation, self.nx = scenario, planner, relaxation, planner.nx
        # T(r, t) in a current that changes in time (the field is then unsteady)
        self.field = filled_field(cached_time_to_go(scenario, knowledge_scale=hyb.knowledge_scale,
                                                    speed=terminal_speed(scenario), unsteady=True))
        self.cell = float(self.field.x[1] - self.field.x[0])
        (ax_, ay), (bx, by) = scenario.start, scenario.goal
        self.approach = ca.DM([bx - ax_, by - ay]) / math.hypot(bx - ax_, by - ay)
        self._last = None  # (xN, p, terms) of the last call

    def __call__(self, xN, p):
        if self._last is not None and self._last[0] is xN and self._last[1] is p:
            return self._last[2]
        terms = self._terms(xN, p)
        self._last = (xN, p, terms)
        return terms

    def _terms(self, xN, p):
        nx, field, hyb = self.nx, self.field, self.scenario.hybrid
        r, goal, tN = xN[:2], p[nx:nx + 2], p[-1] + hyb.horizon
        ground = xN[2:4] + self.planner.planner_current(r, tN)
        T = field.at_time()(r, tN)  # the time to go from the horizon's end, at its time
        grad = ca.gradient(T, r)
        # |grad T| is about 1/V away from the goal and 0 at it: normalize smoothly there
        heading = -grad / ca.sqrt(ca.sumsqr(grad) + (0.05 / field.speed) ** 2)
        rho = ca.sqrt(ca.sumsqr(goal - r) + (GOAL_SMOOTHING * self.cell) ** 2)  # smooth at the goal itself
        line = (goal - r) / rho
        blend = ca.exp(-(rho / (GOAL_BLEND * self.cell)) ** 2)
        distance = blend * rho + (1 - blend) * field.speed * T
        closing = blend * ca.dot(line, ground) + (1 - blend) * (-field.speed * ca.dot(grad, ground))
        # at the goal itself neither gives a direction: there n turns to the start-goal line
        n = blend * (line + 0.05 * self.approach) + (1 - blend) * heading
        n = n / ca.sqrt(ca.sumsqr(n) + 1e-6)
        vehicle = self.scenario.vehicle
        accel, brake = (a * TIME_TO_GO_BRAKE for a in vehicle.line_accel(n, self.relaxation))
        return dict(r=r, ground=ground, water=xN[2:4], distance=distance, closing=closing, heading=n,
                    blend=blend, accel=accel, brake=brake)


def time_to_go_terms(scenario, planner, relaxation=None):
    """The :class:`TimeToGoTerms` the cost and the constraints share, or None for another terminal."""
    return TimeToGoTerms(scenario, planner, relaxation) if scenario.hybrid.terminal == "time_to_go" else None


def terminal_cost(scenario, planner, relaxation=None, terms=None):
    """``cost(x_N, p)`` for :class:`~apf_ocp.model.transcription.MultipleShooting`, p = [x, goal,
    t0]: the cost-to-go at the horizon's end t0 + h (see the module docstring); ``terms``
    the shared :func:`time_to_go_terms`."""
    hyb, nx = scenario.hybrid, planner.nx
    if hyb.terminal == "time_to_go":
        terms = terms or TimeToGoTerms(scenario, planner, relaxation)

        def time_left(xN, p):
            q = terms(xN, p)
            water, n = q["water"], q["heading"]
            across = water - ca.dot(water, n) * n
            # a heuristic: the set's reach across n is taken as its weaker reach along n
            sideways = (1 + math.sqrt(2)) * ca.sqrt(ca.sumsqr(across) + 1e-6) / ca.fmin(q["accel"], q["brake"])
            along = double_integrator_time(q["distance"], q["closing"], q["accel"], q["brake"])
            return ca.sqrt(along ** 2 + sideways ** 2)
        return time_left

    def cost(xN, p):
        r, g, tN = xN[:2], p[nx:nx + 2], p[-1] + hyb.horizon
        v = xN[2:4] + planner.planner_current(r, tN)
        v_des = desired_velocity(scenario, planner, r, v, g, relaxation, tN)
        return planner.phi_goal(r, g) + 0.5 * hyb.velocity_weight * ca.sumsqr(v - v_des)
    return cost


def island_stop_row(scenario, island, r, v, relaxation=None):
    """min(stop, dodge) <= 0 (SX): the ground velocity v at r can still either stop its approach to
    ``island`` or steer past it before the shore grown by ``island_margin`` m, both rows scaled into (-1, 1)
    (:func:`stop_row`):

    * stop: v_n |v_n| <= 2 eta a_n gap, v_n = -v . n the approach along the outward normal n of the
      island's level set at r, a_n the best acceleration along n, eta = TIME_TO_GO_BRAKE, gap the clearance
      less the margin [m] (the bank rows' analogue);
    * dodge: in the island's unit-circle coordinates q = A (r - c), w = A v, the straight line q + w t
      passes the centre at the miss distance b and enters the grown disc (radius rho = 1 + margin / its
      smaller semi-axis) after the distance s_e; a lateral acceleration of 2 (rho - b) |w|^2 / s_e^2 away
      from the centre moves it by rho - b by then.  The row is that acceleration in metres against
      ISLAND_DODGE of the vehicle's best one along it; met when the line misses the disc or leaves it.

    The 2 s horizon sees a shore only once it is within reach, while a fast boat of little thrust
    (0.4 m/s^2 at 10 m/s turns on a 250 m radius) must start to turn or brake long before
    (tidal_strait.toml).  The stop row alone braked the boat where the OCP passes the islands at speed
    (t_f 1.21x the OCP's there, and 1.15x with a 4 s horizon; island.toml with the row on: 1.17x); a boat
    that can still steer past keeps its speed."""
    vehicle, margin = scenario.vehicle, scenario.mission.island_margin
    A_np = np.asarray(island.matrix, float)
    A, c0, A_inv = ca.DM(A_np), ca.DM(island.center), ca.DM(np.linalg.inv(A_np))
    outward = ca.mtimes(A.T, ca.mtimes(A, r - c0))
    normal = outward / ca.sqrt(ca.sumsqr(outward) + 1e-12)
    approach = -ca.dot(v, normal)
    a_n = vehicle.braking_accel(-normal, relaxation) * TIME_TO_GO_BRAKE
    stop = stop_row(approach * ca.sqrt(approach ** 2 + 1e-4), 2 * a_n * (island.clearance(r) - margin),
                    approach ** 2)
    rho = 1.0 + margin / island.size
    q, w = ca.mtimes(A, r - c0), ca.mtimes(A, v)
    speed2 = ca.sumsqr(w)
    w_hat = w / ca.sqrt(speed2 + 1e-12)
    along = -ca.dot(q, w_hat)                       # ahead to the centre's foot on the line [unit radii]
    closest = q + along * w_hat                     # the line's nearest point to the centre
    miss = ca.sqrt(ca.sumsqr(closest) + 1e-12)
    entry = along - ca.sqrt(ca.fmax(rho ** 2 - miss ** 2, 0))  # ahead to the grown disc along the line
    across = closest + 1e-3 * ca.vertcat(-w_hat[1], w_hat[0])  # away from the centre (head-on: to the left)
    side = ca.mtimes(A_inv, across / ca.sqrt(ca.sumsqr(across)))  # ... in metres per unit radius
    side_norm = ca.sqrt(ca.sumsqr(side) + 1e-12)
    a_side = vehicle.braking_accel(-side / side_norm, relaxation) * ISLAND_DODGE  # best along +side
    need = 2 * (rho - miss) * speed2 / ca.fmax(entry, 1e-3) ** 2 * side_norm    # [m/s^2]
    dodge = ca.if_else(ca.logic_and(miss < rho, along > 0), (need - a_side) / (need + ca.fabs(a_side) + 1e-9), -1)
    return ca.fmin(stop, dodge)


def terminal_constraints(scenario, planner, relaxation=None, terms=None):
    """``g(x_N, p) <= 0`` for the time-to-go terminal (module docstring), else None."""
    if scenario.hybrid.terminal != "time_to_go":
        return None
    terms = terms or TimeToGoTerms(scenario, planner, relaxation)
    # a boat slow to stop (tidal_strait.toml: 11.9 horizons) gets the island rows; on island.toml (5.4) the
    # horizon sees enough, and the thesis files keep their rows
    slow = slow_to_stop(scenario)
    islands = scenario.islands if slow else ()
    # the speed row replaces the closing row for a motorboat, whose thrust brakes as hard against v as along n;
    # the sailboat's set does not (sailboat_ferry.toml, 7.7 horizons, with it: not converged at 26.5 m/s)
    speed_row = slow and not scenario.vehicle.sails

    def g(xN, p):
        q = terms(xN, p)
        a, d, s, r, v = q["brake"], q["distance"], q["closing"], q["r"], q["ground"]
        speed = ca.sqrt(ca.sumsqr(v) + 1e-2)  # smooth at rest
        against = scenario.vehicle.braking_accel(v / speed, relaxation) * TIME_TO_GO_BRAKE
        whole = stop_row(ca.sumsqr(v), 2 * against * d)  # it can stop before d in every direction
        if speed_row:
            # s|s| <= 2 a- d along the field's heading n is not kept by braking where n turns (round an island,
            # across a shear): closing at 10 m/s, a turn of n on a 1 km radius adds 0.1 m/s^2 to ds/dt, more
            # than the 0.2 a- the row's margin leaves a 0.4 m/s^2 boat, which rode it past the point of no
            # return (tidal_strait.toml).  Braking against v always keeps |v|^2 <= 2 eta a d, and it implies
            # the closing row (s <= |v| where |V grad T| <= 1).
            rows = [whole]
        else:
            rows = [stop_row(s * ca.sqrt(s ** 2 + 1e-4), 2 * a * d, s ** 2),  # it can stop before the goal
                    q["blend"] * whole]                                       # ... in every direction near it
        if scenario.width is not None:                           # ... and before either bank
            vy = v[1] * ca.sqrt(v[1] ** 2 + 1e-4)
            north, south = (scenario.vehicle.braking_accel(ca.DM(e), relaxation) * TIME_TO_GO_BRAKE
                            for e in ([0.0, 1.0], [0.0, -1.0]))
            rows += [stop_row(vy, 2 * north * (scenario.width - r[1]), v[1] ** 2),
                     stop_row(-vy, 2 * south * r[1], v[1] ** 2)]
        for island in islands:                                   # ... and before each island's shore
            rows.append(island_stop_row(scenario, island, r, v, relaxation))
        return ca.vertcat(*rows)
    return g
