"""The one closed loop: a guidance law against the true plant, its end rules and metrics.

The plant is always the true scenario (``Model.step``, RK4 with substeps on the
true current); a guidance law sees only the state and its own model.  Every
closed-loop method (APF, continuous control, the RH hybrid) is a :class:`Law`
that :func:`simulate` drives; no other code advances the plant.  A run ends at
the finish line, at the goal (within goal_tol, at most speed_tol), at
``t_max``, at the step cap, or when the state stops being finite.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .errors import ScenarioError
from .model import Model
from .results import Compute, Result

#: the most steps one closed-loop run may take
MAX_STEPS = 10_000_000


class Law:
    """A guidance law: ``law(t, x) -> u`` [model units], held for ``law.hold`` [s].

    ``hold`` is read after each call, so a law may hold its controls for varying
    lengths (the hybrid's plan intervals, its APF fallback).  ``counters`` and
    ``iterations`` go into the Result; with ``stops_at_goal`` a run that reaches
    the goal at rest ends there under ``finish = "line"`` too; ``compute_times`` (per update, when the
    law measures its own) replaces the per-call timings; ``commanded_position``,
    when set, is where the law expected to be after the step (Fig. 3.8);
    ``extras(n)`` adds method data for a run of n controls.
    """
    hold: float = 0.1
    stops_at_goal: bool = False
    counters = MappingProxyType({})  # a law that counts things sets its own dict
    iterations: int = 0
    compute_times: list | None = None
    commanded_position = None

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def extras(self, n_controls: int) -> dict:
        return {}


@dataclass
class Rollout:
    """A propagated trajectory: states at t (n+1 rows), controls held over each
    interval (n rows), and why it ended."""
    t: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    ended: str
    step_times: list = field(default_factory=list)
    commanded_positions: np.ndarray | None = None


def initial_state(scenario) -> np.ndarray:
    """The start [m] and, for vehicles with velocity states, mission.start_velocity."""
    x0 = list(scenario.start)
    if scenario.vehicle.has_velocity_state:
        x0 += list(scenario.mission.start_velocity)
    return np.array(x0, float)


def goal_state(scenario) -> np.ndarray:
    """The goal [m] and, for vehicles with velocity states, mission.goal_velocity."""
    x = list(scenario.goal)
    if scenario.vehicle.has_velocity_state:
        x += list(scenario.mission.goal_velocity)
    return np.array(x, float)


def ground_velocities(model: Model, states, controls) -> np.ndarray:
    """Ground velocity at every node; a node uses the control of the interval it starts
    (the last node the last control)."""
    n = len(states)
    out = np.zeros((n, 2))
    for k in range(n):
        u = controls[min(k, len(controls) - 1)] if len(controls) else np.zeros(model.nu)
        out[k] = np.asarray(model.ground_velocity(states[k], u)).ravel()
    return out


def crossed_line(mission, start_y: float, goal_y: float, y: float) -> bool:
    """Whether y has reached the finish line (the goal's y, within finish_tol)."""
    sign = 1.0 if goal_y >= start_y else -1.0
    return sign * (y - goal_y) >= -mission.finish_tol


def simulate(model: Model, law: Law, x0=None, mission=None, t_max: float | None = None,
             progress=None) -> Rollout:
    """Run ``law(t, x) -> u`` in closed loop with the true plant ``model.step``,
    holding each control for ``law.hold`` [s], until an end rule fires (see the
    module docstring)."""
    scenario = model.scenario
    mission = mission or scenario.mission
    t_max = mission.t_max if t_max is None else t_max
    if x0 is None:
        x0 = initial_state(scenario)
    goal = np.asarray(scenario.goal, float)
    start_y, goal_y = scenario.start[1], scenario.goal[1]
    if t_max / law.hold > MAX_STEPS:
        raise ScenarioError(f"t_max / dt = {t_max / law.hold:.3g} steps is more than the {MAX_STEPS:.0e} a run "
                            "may take", "mission.t_max", scenario.source)
    ts, xs, us, cmd, step_times = [0.0], [np.asarray(x0, float)], [], [], []
    ended = "t_max"
    x, t = xs[0], 0.0
    for k in range(MAX_STEPS):
        if t >= t_max - 1e-9:
            break
        tic = time.perf_counter()
        u = np.asarray(law(t, x), float).ravel()
        step_times.append(time.perf_counter() - tic)
        dt = law.hold
        cmd.append(law.commanded_position)
        x_next = np.asarray(model.step(x, u, dt)).ravel()
        if not np.all(np.isfinite(x_next)):
            ended = "non_finite"
            cmd.pop()
            break
        t = t + dt
        us.append(u)
        ts.append(t)
        xs.append(x_next)
        x = x_next
        if progress is not None and k % 200 == 0:
            progress(t, t_max)
        if mission.finish == "line" and crossed_line(mission, start_y, goal_y, x[1]):
            _end_on_line(model, ts, xs, u, goal_y)
            ended = "finish_line"
            break
        if mission.finish == "goal" or law.stops_at_goal:
            speed = float(np.linalg.norm(np.asarray(model.ground_velocity(x, u)).ravel()))
            if np.linalg.norm(x[:2] - goal) <= mission.goal_tol and speed <= mission.speed_tol:
                ended = "goal"
                break
    else:
        ended = "step_cap"
    commanded = None
    if cmd and all(c is not None for c in cmd):
        commanded = np.array(cmd, float)
    return Rollout(np.array(ts), np.array(xs), np.array(us).reshape(len(us), model.nu),
                   ended, step_times, commanded)


def _end_on_line(model, ts, xs, u, goal_y):
    """If the last interval passed the finish line, end it on the line: integrate
    that interval again for the fraction of dt that reaches y = goal_y (a few
    safeguarded secant steps on the plant), so t_f does not depend on dt."""
    x0, dt = xs[-2], ts[-1] - ts[-2]
    f0, f1 = x0[1] - goal_y, xs[-1][1] - goal_y
    if f0 * f1 >= 0:
        return
    lo, hi, flo, fhi = 0.0, dt, f0, f1
    for _ in range(60):
        h = hi - fhi * (hi - lo) / (fhi - flo)
        if not lo < h < hi:
            h = 0.5 * (lo + hi)
        xh = np.asarray(model.step(x0, u, h)).ravel()
        fh = xh[1] - goal_y
        if abs(fh) < 1e-12 or hi - lo < 1e-14:
            break
        if fh * flo < 0:
            hi, fhi = h, fh
        else:
            lo, flo = h, fh
    xs[-1] = xh
    ts[-1] = ts[-2] + h


def metrics(model: Model, states, controls, t) -> dict:
    """t_f, final state, x-distance from goal, position error, final speed, total distance."""
    scenario = model.scenario
    goal = np.asarray(scenario.goal, float)
    vel = ground_velocities(model, states, controls)
    final = states[-1]
    path = np.diff(states[:, :2], axis=0)
    return {
        "t_f": float(t[-1]),
        "final_state": {"x": float(final[0]), "y": float(final[1]),
                        "vx": float(vel[-1, 0]), "vy": float(vel[-1, 1])},
        "x_distance_from_goal": float(abs(final[0] - goal[0])),
        "position_error": float(np.linalg.norm(final[:2] - goal)),
        "final_speed": float(np.linalg.norm(vel[-1] - np.asarray(scenario.mission.goal_velocity))),
        "total_distance": float(np.sum(np.linalg.norm(path, axis=1))),
        "velocity": vel,
    }


def build_result(method: str, model: Model, t, states, controls, control_t, *, build_s: float,
                 solve_s: float, step_times=(), iterations: int = 0, ended: str = "",
                 counters=None, settings=None, extra=None, status: str | None = None,
                 message: str = "") -> Result:
    """Assemble a :class:`Result` from a trajectory; status "converged" when the final
    position is within goal_tol and the final speed within speed_tol."""
    scenario = model.scenario
    mission = scenario.mission
    m = metrics(model, states, controls, t)
    if status is None:
        ok = m["position_error"] <= mission.goal_tol and m["final_speed"] <= mission.speed_tol
        if ended == "non_finite":
            status, message = "failed", message or "the state became non-finite"
        elif ok:
            status = "converged"
        else:
            status = "not_converged"
            why = []
            if m["position_error"] > mission.goal_tol:
                why.append(f"ended {m['position_error']:.2f} m from the goal (goal_tol {mission.goal_tol:g} m)")
            if m["final_speed"] > mission.speed_tol:
                why.append(f"final speed {m['final_speed']:.2f} m/s (speed_tol {mission.speed_tol:g} m/s)")
            if ended == "t_max":
                why.append(f"stopped at t_max = {mission.t_max:g} s")
            message = message or "; ".join(why)
    vel = m.pop("velocity")
    steps = list(step_times)
    trajectory = {"t": list(map(float, t))}
    for i, name in enumerate(scenario.vehicle.states[:2]):
        trajectory[name] = states[:, i].tolist()
    trajectory["vx"], trajectory["vy"] = vel[:, 0].tolist(), vel[:, 1].tolist()
    if scenario.vehicle.has_velocity_state:
        trajectory["vx_water"], trajectory["vy_water"] = states[:, 2].tolist(), states[:, 3].tolist()
    ctrl = {"t": list(map(float, control_t))}
    ctrl.update(scenario.vehicle.report_controls(controls))
    compute = Compute(total_s=build_s + solve_s, build_s=build_s, solve_s=solve_s, steps=len(steps),
                      per_step_median_s=float(np.median(steps)) if steps else 0.0,
                      per_step_max_s=float(np.max(steps)) if steps else 0.0, iterations=int(iterations))
    return Result(method=method, scenario=scenario.name, status=status, compute=compute,
                  trajectory=trajectory, controls=ctrl, message=message or f"ended at {ended}",
                  counters=dict(counters or {}), settings=dict(settings or {}), extra=dict(extra or {}), **m)


def run_law(method: str, model: Model, law: Law, build_s: float, progress=None, settings=None) -> Result:
    """Simulate ``law`` on ``model``'s plant and report it: the one path of every
    closed-loop method (``build_s`` is the model and law set-up time)."""
    tic = time.perf_counter()
    roll = simulate(model, law, progress=progress)
    solve_s = time.perf_counter() - tic
    n = len(roll.controls)
    extra = dict(law.extras(n))
    if roll.commanded_positions is not None:
        extra["commanded_positions"] = {"x": roll.commanded_positions[:, 0].tolist(),
                                        "y": roll.commanded_positions[:, 1].tolist()}
    step_times = roll.step_times if law.compute_times is None else law.compute_times
    return build_result(method, model, roll.t, roll.states, roll.controls, roll.t, build_s=build_s,
                        solve_s=solve_s, step_times=step_times, iterations=law.iterations, ended=roll.ended,
                        counters=law.counters, settings=settings, extra=extra)
