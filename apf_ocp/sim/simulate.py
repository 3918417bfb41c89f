"""The one closed loop: a guidance law against the true plant, its end rules and metrics.

The plant is always the true scenario (``Model.step``, RK4 with substeps on the
true current); a guidance law sees only the state and its own model.  Every
closed-loop method (APF, continuous control, the RH hybrid) is a :class:`Law`
that :func:`simulate` drives; no other code advances the plant.  A run ends at
the finish line, at the goal (within goal_tol, at most speed_tol), at
``t_max``, at the step cap, when the state stops being finite, or when the path
leaves the true field's gridded data (``left_grid``).  The plant and the law see
the absolute time t [s] from the start.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .contact import first_contact, onto_banks, root_in_step
from ..world.domain import check_current, left_grids
from ..errors import CtrlC, ScenarioError, caused_by_interrupt
from ..model.model import Model
from .results import Compute, Result

#: the most steps one closed-loop run may take
MAX_STEPS = 10_000_000
#: a command counts as limited when it asks for more than this much beyond the
#: vehicle's limit (below: an NLP's constraint tolerance); it is clipped either way
LIMIT_TOL = 1e-6
#: run endings that are the Result's status (the message says where and when)
ENDINGS = ("hit_bank", "collision", "diverged", "interrupted", "left_grid")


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

    def warnings(self) -> list[str]:
        """Plain sentences about the run (e.g. every sail solve fell back)."""
        return []


@dataclass
class Rollout:
    """A propagated trajectory: states at t (n+1 rows), the applied controls held
    over each interval (n rows), why it ended (``detail`` says where and when for
    a contact or a divergence), and how often the plant limited the command."""
    t: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    ended: str
    step_times: list = field(default_factory=list)
    commanded_positions: np.ndarray | None = None
    detail: str = ""
    limited_steps: int = 0
    max_command_ratio: float = 0.0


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


def ground_velocities(model: Model, states, controls, t) -> np.ndarray:
    """Ground velocity at every node (at its time t [s]); a node uses the control of the
    interval it starts (the last node the last control)."""
    n = len(states)
    out = np.zeros((n, 2))
    for k in range(n):
        u = controls[min(k, len(controls) - 1)] if len(controls) else np.zeros(model.nu)
        out[k] = np.asarray(model.ground_velocity(states[k], u, t[k])).ravel()
    return out


def crossed_line(mission, start_y: float, goal_y: float, y: float) -> bool:
    """Whether y has reached the finish line (the goal's y, within finish_tol)."""
    sign = 1.0 if goal_y >= start_y else -1.0
    return sign * (y - goal_y) >= -mission.finish_tol


def simulate(model: Model, law: Law, x0=None, mission=None, t_max: float | None = None,
             progress=None) -> Rollout:
    """Run ``law(t, x) -> u`` in closed loop with the true plant, holding each
    control for ``law.hold`` [s], until an end rule fires (see the module
    docstring).  The plant applies the vehicle's limits to the command
    (``Vehicle.apply_limits``); the Rollout holds the applied controls."""
    scenario = model.scenario
    mission = mission or scenario.mission
    t_max = mission.t_max if t_max is None else t_max
    if x0 is None:
        x0 = initial_state(scenario)
    goal, goal_velocity = np.asarray(scenario.goal, float), np.asarray(mission.goal_velocity, float)
    start_y, goal_y = scenario.start[1], scenario.goal[1]
    line_y = goal_y if mission.finish == "line" else None
    if t_max / law.hold > MAX_STEPS:
        raise ScenarioError(f"t_max / dt = {t_max / law.hold:.3g} steps is more than the {MAX_STEPS:.0e} a run "
                            "may take", "mission.t_max", scenario.source)
    check_current(model, np.asarray(x0, float)[:2, None], "the start")
    roll = Rollout(np.zeros(0), np.zeros(0), np.zeros(0), "t_max")
    ts, xs, us, cmd = [0.0], [np.asarray(x0, float)], [], []
    x, t = xs[0], 0.0
    stop = CtrlC()  # Ctrl-C only sets a flag that the loop reads between steps
    try:
        for k in range(MAX_STEPS):
            if t >= t_max - 1e-9:
                break
            if stop.pressed:
                raise KeyboardInterrupt
            tic = time.perf_counter()
            command = np.asarray(law(t, x), float).ravel()
            roll.step_times.append(time.perf_counter() - tic)
            dt = law.hold
            u, ratio = scenario.vehicle.apply_limits(command, scenario.wind)
            roll.max_command_ratio = max(roll.max_command_ratio, ratio)
            roll.limited_steps += int(ratio > 1.0 + LIMIT_TOL)
            x_next, positions = (np.asarray(v) for v in model.step_path(x, u, dt, t))
            x_next = x_next.ravel()
            if model.grids:  # off the data the interpolated field is 0, not the current: stop before
                on = positions if scenario.width is None else np.vstack(  # past a bank: the bank's end rules
                    [positions[0], np.clip(positions[1], 0.0, scenario.width)])
                off, why = left_grids(model.grids, on, t + dt * np.linspace(0, 1, positions.shape[1]))
                if off >= 0:
                    roll.ended, roll.detail = "left_grid", why
                    break
            speed = float(np.linalg.norm(np.asarray(model.ground_velocity(x_next, u, t + dt)).ravel()))
            if not np.all(np.isfinite(x_next)):  # a current that is not finite here is bad input
                check_current(model, np.c_[x[:2], positions], f"where the run goes at t = {t:.4g} s", t)
            if not (np.all(np.isfinite(x_next)) and speed <= mission.max_speed):
                roll.ended = "diverged"
                roll.detail = (f"the state became non-finite at t = {t + dt:.4g} s" if not np.isfinite(speed)
                               else f"ground speed {speed:.4g} m/s passed mission.max_speed "
                                    f"({mission.max_speed:g} m/s) at t = {t + dt:.4g} s")
                break
            cmd.append(law.commanded_position)
            contact = first_contact(scenario, positions, line_y)
            if contact is not None:
                h, x_next = _contact_state(model, x, u, dt, t, positions.shape[1] - 1, contact)
                roll.ended = "hit_bank" if contact.kind == "bank" else "collision"
                roll.detail = _contact_text(scenario, contact, t + h, x_next)
                t = t + h
                us.append(u)
                ts.append(t)
                xs.append(x_next)
                break
            x_next = onto_banks(x_next, scenario.width)  # within BANK_TOL beyond a bank is on it
            t = t + dt
            us.append(u)
            ts.append(t)
            xs.append(x_next)
            x = x_next
            if progress is not None and k % 200 == 0:
                progress(t, t_max)
            if line_y is not None and crossed_line(mission, start_y, goal_y, x[1]):
                _end_on_line(model, ts, xs, u, goal_y)
                roll.ended = "finish_line"
                break
            if mission.finish == "goal" or law.stops_at_goal:
                speed = float(np.linalg.norm(np.asarray(model.ground_velocity(x, u, t)).ravel() - goal_velocity))
                if np.linalg.norm(x[:2] - goal) <= mission.goal_tol and not arrives_too_fast(scenario, speed, mission):
                    roll.ended = "goal"
                    break
        else:
            roll.ended = "step_cap"
    except (KeyboardInterrupt, SystemError) as exc:  # Ctrl-C; inside CasADi it can come as a SystemError
        if not caused_by_interrupt(exc):
            raise
        roll.ended, roll.detail = "interrupted", f"interrupted at t = {t:.4g} s"
    finally:
        stop.restore()
    if cmd and len(cmd) == len(us) and all(c is not None for c in cmd):
        roll.commanded_positions = np.array(cmd, float)
    roll.t, roll.states = np.array(ts), np.array(xs)
    roll.controls = np.array(us).reshape(len(us), model.nu)
    return roll


def _contact_state(model, x, u, dt, t, substeps, contact):
    """(time into the step, state) where the path from (x, t) meets the bank (exactly,
    by a root of y - bank on the plant) or the island's shore (along the chord)."""
    h = contact.time(dt, substeps)
    step = _step_from(model, t)
    if contact.kind == "bank":
        lo, hi = contact.segment * dt / substeps, (contact.segment + 1) * dt / substeps
        f = (lambda xx: xx[1] - contact.bank_y)
        x_lo = np.asarray(step(x, u, lo)).ravel() if lo > 0 else x
        x_hi = np.asarray(step(x, u, hi)).ravel()
        if f(x_lo) * f(x_hi) < 0:
            h, xh = root_in_step(step, x, u, lo, hi, f, f(x_lo), f(x_hi))
        else:
            xh = np.asarray(step(x, u, h)).ravel() if h > 0 else x.copy()
        xh[1] = contact.bank_y  # on the bank, not a rounding error beyond it
        return h, xh
    return h, (np.asarray(step(x, u, h)).ravel() if h > 0 else x.copy())


def _step_from(model, t):
    """The plant's step (x, u, h) -> x_next from time t [s]."""
    return lambda x, u, h: model.step(x, u, h, t)


def _contact_text(scenario, contact, t, x) -> str:
    if contact.kind == "bank":
        side = "near" if contact.bank_y == 0.0 else "far"
        return f"hit the {side} bank (y = {contact.bank_y:g} m) at x = {x[0]:.2f} m, t = {t:.3f} s"
    island = scenario.islands[contact.island]
    return (f"hit island {contact.island} (centre ({island.center[0]:g}, {island.center[1]:g})) at "
            f"({x[0]:.2f}, {x[1]:.2f}) m, t = {t:.3f} s")


def _end_on_line(model, ts, xs, u, goal_y):
    """If the last interval passed the finish line, end it on the line: integrate
    that interval again for the fraction of dt that reaches y = goal_y, so t_f
    does not depend on dt."""
    x0, dt = xs[-2], ts[-1] - ts[-2]
    f0, f1 = x0[1] - goal_y, xs[-1][1] - goal_y
    if f0 * f1 >= 0:
        return
    h, xs[-1] = root_in_step(_step_from(model, ts[-2]), x0, u, 0.0, dt, lambda xx: xx[1] - goal_y, f0, f1)
    xs[-1][1] = goal_y  # the root holds to 1e-12 m: on the line, not a rounding error past it (or past a bank)
    ts[-1] = ts[-2] + h


def metrics(model: Model, states, controls, t) -> dict:
    """t_f, final state, x-distance from goal, position error, final speed, total distance."""
    scenario = model.scenario
    goal = np.asarray(scenario.goal, float)
    vel = ground_velocities(model, states, controls, t)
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
                 message: str = "", warnings=()) -> Result:
    """Assemble a :class:`Result` from a trajectory.  The status is the run's end
    when that was a contact, a divergence or an interruption (``ended`` one of
    ``ENDINGS``, ``message`` where and when); otherwise "converged" when the final
    position is within goal_tol and the final speed within speed_tol."""
    scenario = model.scenario
    mission = scenario.mission
    m = metrics(model, states, controls, t)
    if status is None:
        fast = arrives_too_fast(scenario, m["final_speed"])
        ok = m["position_error"] <= mission.goal_tol and not fast
        if ended in ENDINGS:
            status = ended
        elif ok:
            status = "converged"
        else:
            status = "not_converged"
            why = []
            if m["position_error"] > mission.goal_tol:
                why.append(f"ended {beyond(m['position_error'], mission.goal_tol)} m from the goal > goal_tol "
                           f"{mission.goal_tol:g} m")
            if fast:
                why.append(f"final speed {beyond(m['final_speed'], mission.speed_tol)} m/s > speed_tol "
                           f"{mission.speed_tol:g} m/s")
            if ended == "t_max":
                why.append(f"stopped at t_max = {mission.t_max:g} s")
            if ended == "step_cap":
                why.append(f"stopped after {MAX_STEPS:.0e} steps")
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
                  counters=dict(counters or {}), settings=dict(settings or {}), extra=dict(extra or {}),
                  warnings=list(warnings), **m)


def arrives_too_fast(scenario, ground_speed_error: float, mission=None) -> bool:
    """The speed half of the one arrival rule: the final ground velocity is more than
    ``speed_tol`` [m/s] from ``mission.goal_velocity``.  A vehicle without a velocity state
    (its speed through the water is fixed) cannot stop, so only its position is judged."""
    mission = mission or scenario.mission
    return scenario.vehicle.has_velocity_state and ground_speed_error > mission.speed_tol


def beyond(value: float, limit: float) -> str:
    """``value`` with the digits that show it is beyond ``limit`` (0.504, not 0.50)."""
    for digits in range(2, 10):
        text = f"{value:.{digits}f}"
        if (float(text) > limit) == (value > limit) and float(text) != limit:
            return text
    return repr(value)


def run_warnings(scenario, roll: Rollout, law: Law) -> list[str]:
    """Plain sentences about a closed-loop run that its status does not say."""
    out = []
    if roll.limited_steps:
        out.append(f"the plant limited the commanded control {roll.limited_steps} of {len(roll.controls)} times "
                   f"(the largest command was {roll.max_command_ratio:.3g} times what the vehicle can do)")
    wind = scenario.wind
    if scenario.vehicle.sails and wind is not None and wind.speed == 0:
        out.append("the wind speed is 0: the sailboat has nothing to sail with")
    return out + list(law.warnings())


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
    counters = {**law.counters, "limited_steps": roll.limited_steps, "max_command_ratio": roll.max_command_ratio}
    return build_result(method, model, roll.t, roll.states, roll.controls, roll.t, build_s=build_s,
                        solve_s=solve_s, step_times=step_times, iterations=law.iterations, ended=roll.ended,
                        counters=counters, settings=settings, extra=extra, message=roll.detail,
                        warnings=run_warnings(model.scenario, roll, law))
