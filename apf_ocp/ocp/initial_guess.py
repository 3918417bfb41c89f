"""Initial guesses for the OCP: straight lines and their multi-start variants, detours round
the islands, the time-to-go path, and a solution interpolated onto another grid (the APF
rollout is the guidance's: :mod:`apf_ocp.guidance.apf_rollout`).

The minimum-time problem has several local optima and what a local solver finds
depends on where it starts, so the guesses are data the caller chooses among
(see :func:`apf_ocp.ocp.solve_problem`).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from ..zermelo.field import cached_time_to_go
from ..sim.simulate import goal_state, initial_state
from ..model.nlp_solvers import Solution

#: multi-start: final-time factors about the heuristic guess, one per start
TIME_FACTORS = (1.0, 1.3, 0.8, 1.6, 1.15, 0.9)


def rollout(step: ca.Function, x0, controls, dt, t0: float = 0.0) -> np.ndarray:
    """States under piecewise-constant ``controls`` through ``step(x, u, dt, t)``
    from time t0 [s] (N+1 rows)."""
    xs = [np.asarray(x0, float)]
    for k, u in enumerate(controls):
        xs.append(np.asarray(step(xs[-1], u, dt, t0 + k * dt)).ravel())
    return np.array(xs)


def time_guess(problem) -> float:
    """``ocp.t_f_guess`` if set, else the vehicle's rough transit time [s]."""
    sc = problem.scenario
    if problem.settings.t_f_guess > 0:
        return problem.settings.t_f_guess
    dist = float(np.hypot(sc.goal[0] - sc.start[0], sc.goal[1] - sc.start[1]))
    return sc.vehicle.time_guess(dist, sc.wind)


def default_controls(problem) -> np.ndarray:
    """The control of the default straight-line guess: the middle of a relaxed
    problem's convexified set (no drag), or the vehicle's neutral control."""
    sc, relaxation = problem.scenario, problem.relaxation
    if relaxation is not None:
        return np.array(list(relaxation.center) + [0.0] * (len(relaxation.controls) - 2), float)
    heading = math.atan2(sc.goal[1] - sc.start[1], sc.goal[0] - sc.start[0])
    return np.array(sc.vehicle.guess_control(sc.wind, heading), float)


def line_guess(problem, t_f: float, controls=None) -> np.ndarray:
    """States on the straight line start -> goal (velocity of a rest-to-rest
    profile), controls given or the default."""
    sc, N = problem.scenario, problem.nodes
    start, goal = initial_state(sc), goal_state(sc)
    s = np.linspace(0.0, 1.0, N + 1)
    states = start[None, :] + s[:, None] * (goal - start)[None, :]
    if sc.vehicle.has_velocity_state:
        d = np.asarray(sc.goal) - np.asarray(sc.start)
        speed_profile = 6.0 * s * (1.0 - s) / t_f  # derivative of 3s^2 - 2s^3
        states[:, 2:4] = speed_profile[:, None] * d[None, :]
        states[:, :2] = np.asarray(sc.start)[None, :] + (3 * s ** 2 - 2 * s ** 3)[:, None] * d[None, :]
    if controls is None:
        controls = default_controls(problem)
    return problem.nlp.pack(states, np.broadcast_to(controls, (N, problem.nlp.nu)), t_f)


def guesses(problem, count: int) -> list[tuple[str, np.ndarray]]:
    """``count`` initial guesses for ``problem``, the default one first: straight
    rest-to-rest lines with final times around the heuristic guess and the
    vehicle's variants of its control (a sail's angle spread over its range, with
    and without drag); a relaxed problem varies the final time only."""
    sc = problem.scenario
    t0 = time_guess(problem)
    base = default_controls(problem)
    out = []
    for k in range(count):
        f = TIME_FACTORS[k % len(TIME_FACTORS)]
        u, label = (list(base), "") if problem.relaxation is not None else sc.vehicle.guess_variant(base, k, sc.wind)
        out.append((f"line T={t0 * f:.3g}s{label}", line_guess(problem, t0 * f, np.array(u, float))))
    return out


def interpolate_solution(sol: Solution, nodes: int):
    """A solution on another grid: states linearly, controls piecewise constant."""
    n = len(sol.controls)
    tc = np.linspace(0.0, sol.t_f, n + 1)
    tf = np.linspace(0.0, sol.t_f, nodes + 1)
    states = np.array([np.interp(tf, tc, sol.states[:, i]) for i in range(sol.states.shape[1])]).T
    mid = 0.5 * (tf[:-1] + tf[1:])
    idx = np.minimum((mid / (sol.t_f / n)).astype(int), n - 1)
    return states, sol.controls[idx], sol.t_f


def path_guess(problem, path, T: float) -> np.ndarray:
    """The polyline ``path`` ((n, 2) [m], start to goal) travelled in ``T`` [s] as a guess on
    the OCP grid: a vehicle with a velocity state goes rest to rest along it (as
    :func:`line_guess`), velocities through the water from the ground velocity less the
    planner's current, the default controls; the heading boat at a steady pace, its
    headings those of its velocity through the water."""
    sc, N = problem.scenario, problem.nodes
    path = np.asarray(path, float)
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))]
    s = np.linspace(0.0, 1.0, N + 1)
    rest_to_rest = sc.vehicle.has_velocity_state
    along = ((3 * s ** 2 - 2 * s ** 3) if rest_to_rest else s) * arc[-1]
    states = np.zeros((N + 1, len(sc.vehicle.states)))
    states[:, 0], states[:, 1] = np.interp(along, arc, path[:, 0]), np.interp(along, arc, path[:, 1])
    T = min(T, problem.settings.t_f_max)
    if not rest_to_rest:
        return problem.nlp.pack(states, steady_pace_controls(problem, states, T), T)
    tangent = np.gradient(states[:, :2], axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True) + 1e-300
    ground = tangent * (6.0 * s * (1.0 - s) / T * arc[-1])[:, None]
    current = np.asarray(problem.planner.planner_current(states[:, :2].T, 0.0)).T
    states[:, 2:4] = ground - current
    states[0], states[-1] = initial_state(sc), goal_state(sc)
    controls = np.broadcast_to(default_controls(problem), (N, problem.nlp.nu))
    return problem.nlp.pack(states, controls, T)


#: islands whose grown shore comes within this fraction of the start-goal distance of the
#: straight line are on the way; at most DETOUR_ISLANDS of them (the nearest) get a side each
DETOUR_CORRIDOR = 0.15
DETOUR_ISLANDS = 3


def detour_guesses(problem) -> list[tuple[str, np.ndarray]]:
    """One guess per way round the islands on the way (homotopy classes): for each choice
    of side (left or right of the start-goal line) for each island near the line, the
    polyline through a waypoint beside each island (its extent across the line, the
    margin and a tenth of its size further out), in the order they come along the line,
    travelled in the heuristic time stretched by the path's length.  Choices whose
    waypoint is off the water (past a bank, inside another island) are left out."""
    sc = problem.scenario
    margin = sc.mission.island_margin
    a, b = np.asarray(sc.start, float), np.asarray(sc.goal, float)
    d = b - a
    length = float(np.hypot(*d))
    if not sc.islands or length == 0.0:
        return []
    e = d / length
    n = np.array([-e[1], e[0]])  # left of the line
    near = []
    for island in sc.islands:
        c = np.asarray(island.center, float)
        along = float(np.clip((c - a) @ e, 0.0, length))
        offset = float(np.hypot(*(c - (a + along * e))))
        extent = float(np.hypot(*(np.linalg.inv(island.matrix).T @ n)))  # half-width across the line
        if offset - extent - margin <= DETOUR_CORRIDOR * length and 0.0 < (c - a) @ e < length:
            near.append((offset - extent, along, c, extent + margin + 0.1 * island.size + 1.0))
    near = sorted(sorted(near, key=lambda q: q[0])[:DETOUR_ISLANDS], key=lambda q: q[1])
    T0 = time_guess(problem)
    out = []
    for sides in range(2 ** len(near)):
        points, label = [a], []
        for i, (_, along, c, reach) in enumerate(near):
            side = 1.0 if (sides >> i) & 1 == 0 else -1.0
            base = a + (((c - a) @ e)) * e  # the centre's foot on the line
            across = float((c - base) @ n) + side * reach
            points.append(base + across * n)
            label.append("L" if side > 0 else "R")
        points.append(b)
        path = np.array(points)
        wet = all(sc.width is None or 0.0 <= p[1] <= sc.width for p in path[1:-1])
        wet = wet and all(island.clearance(p) > margin for p in path[1:-1] for island in sc.islands)
        if wet:
            stretch = float(np.sum(np.hypot(*np.diff(path, axis=0).T))) / length
            out.append((f"detour {''.join(label)}", path_guess(problem, path, T0 * stretch)))
    return out


def time_to_go_guess(problem) -> tuple[np.ndarray, str]:
    """(w, label): the time-to-go field's characteristic path from the start (see
    :mod:`apf_ocp.time_to_go`), resampled onto the OCP grid.

    - The heading boat: in the path's own time; the heading of each interval is that
      of the velocity through the water there, and T the path's time.
    - Vehicles with a velocity state (their field is a speed reduction, so its times are
      not theirs): the path's geometry, travelled rest to rest in the heuristic time
      (``ocp.t_f_guess`` or the vehicle's), velocities through the water from it, and the
      default controls (the middle of a relaxed problem's set)."""
    sc, N = problem.scenario, problem.nodes
    if sc.vehicle.kind != "heading_boat" and not sc.vehicle.has_velocity_state:
        raise ScenarioError(f"the time-to-go guess does not cover the {sc.vehicle.kind}", "ocp.initial_guess",
                            sc.source)
    ttg = cached_time_to_go(sc, knowledge_scale=problem.settings.knowledge_scale)
    t, path = ttg.characteristic_path(sc.start)
    label = f"time-to-go characteristic (T = {float(t[-1]):.4f} s, {ttg.resolution:g} m grid)"
    if sc.vehicle.has_velocity_state:
        T = time_guess(problem)
        return path_guess(problem, path, T), label + f", in {T:.3g} s"
    T = min(float(t[-1]), problem.settings.t_f_max)
    tn = np.linspace(0.0, float(t[-1]), N + 1)
    states = np.column_stack([np.interp(tn, t, path[:, 0]), np.interp(tn, t, path[:, 1])])
    return problem.nlp.pack(states, steady_pace_controls(problem, states, float(t[-1])), T), label


def steady_pace_controls(problem, states, T: float) -> np.ndarray:
    """The controls of a vehicle without a velocity state that moves between the rows of
    ``states`` (N + 1 positions [m]) in equal intervals of T / N [s]: the heading of its
    velocity through the water (ground velocity less the planner's current), or, over a
    relaxed control set, that velocity itself, clipped into the box."""
    N = problem.nodes
    current = np.asarray(problem.planner.planner_current(np.asarray(states)[:-1, :2].T, 0.0)).T
    water = np.diff(np.asarray(states)[:, :2], axis=0) / (T / N) - current
    if problem.relaxation is not None:
        lbu, ubu = problem.nlp.control_bounds(0)
        return np.clip(water, lbu[:2], ubu[:2])
    return np.arctan2(water[:, 1], water[:, 0])[:, None]
