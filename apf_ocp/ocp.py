"""The minimum-time optimal control problem (Eq. 3.8) on the compiled model.

min T  s.t.  x_{k+1} = F(x_k, u_k, T/N),  x_0 = start,  x_N = goal,
             u_lo <= u_k <= u_hi,  g(u_k) <= 0,  0 <= y_k <= width (banks).

F is RK4 with substeps on the planner's model ("rk4"), or the Appendix A
closed-form step that Listings B.4-B.6 use ("thesis").  The NLP is built once
per (scenario, settings) by :class:`~apf_ocp.transcription.MultipleShooting`;
the problem has several local optima, so by default several initial guesses
are solved and the best optimum is kept.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace

import casadi as ca
import numpy as np

from .checks import integer
from .contact import first_contact
from .discretization import step_function, thesis_step
from .domain import check_current, grid_bounds, left_grids
from .errors import ScenarioError
from .islands import path_constraints
from .initial_guess import apf_guess, guesses, interpolate_solution, rollout, time_to_go_guess
from .model import Model, compile_model
from .results import Result
from .simulate import ENDINGS, Law, build_result, goal_state, initial_state, simulate
from .transcription import MultipleShooting, Solution

#: RK4 substeps per interval for the open-loop check on the true plant
CHECK_SUBSTEPS = 50
#: holds per interval when the propagated OCP plays its plan on the plant (7 x 8 RK4 substeps)
PROPAGATE_SPLIT = 7


@dataclass
class OCPProblem:
    """A built minimum-time NLP and what it was built from.

    ``relaxation`` is set when the NLP is over the vehicle's convexified control
    set; ``relaxed`` and ``coarse`` hold the seeding NLPs once built.
    """
    scenario: object
    model: Model
    planner: Model
    step: ca.Function
    nlp: MultipleShooting
    build_s: float
    settings: object
    relaxation: object = None
    relaxed: "OCPProblem | None" = None
    coarse: "OCPProblem | None" = None

    @property
    def nodes(self):
        return self.nlp.N

    def parameters(self, start=None, goal=None, t0: float = 0.0) -> np.ndarray:
        """p = [start, goal, t0]: t0 [s] is the absolute time of the start."""
        start = initial_state(self.scenario) if start is None else np.asarray(start, float)
        goal = goal_state(self.scenario) if goal is None else np.asarray(goal, float)
        return np.concatenate([start, goal, [t0]])


def build_ocp(scenario, relaxed: bool = False, symbolic: str | None = None, solver_options=None,
              **overrides) -> OCPProblem:
    """Build the NLP once for ``scenario`` (its ``[ocp]`` settings, with ``overrides``
    as keyword arguments of :class:`~apf_ocp.settings.OCPSettings`).  ``symbolic``
    ("SX" or "MX", default ``ocp.transcription``): "MX" calls one mapped stage
    Function for all intervals (fast builds, small generated C);
    ``solver_options`` are passed to the NLP solver.

    ``relaxed`` builds the same OCP over the vehicle's convexified control set
    (:meth:`~apf_ocp.vehicles.Vehicle.relaxation`) instead.
    """
    settings = replace(scenario.ocp, **overrides) if overrides else scenario.ocp
    symbolic = symbolic or settings.transcription
    tic = time.perf_counter()
    model = compile_model(scenario)
    scale = settings.knowledge_scale
    planner = compile_model(scenario, knowledge_scale=scale)
    vehicle = scenario.vehicle
    vehicle.check_plannable(scenario.source, scenario.wind)
    line = np.linspace(scenario.start, scenario.goal, 21).T  # a current that is not finite there is bad input
    check_current(model, line, "on the straight line from the start to the goal")
    check_current_speed(model, line)
    nx = len(vehicle.states)
    relaxation = vehicle.relaxation(scenario.wind) if relaxed else None
    if relaxed and relaxation is None:
        raise ValueError(f"{vehicle.kind} has no control relaxation")
    if relaxation is None:
        dynamics, nu = planner.planner_dynamics, len(vehicle.controls)
        lbu, ubu = vehicle.control_bounds(scenario.wind)
        path = vehicle.path_constraints
    else:
        nu = len(relaxation.controls)
        xs, ws, ts = ca.SX.sym("x", nx), ca.SX.sym("w", nu), ca.SX.sym("t")
        cur = planner.planner_current(xs[:2], ts)
        dynamics = ca.Function("relaxed_dynamics", [xs, ws, ts], [relaxation.dynamics(xs, ws, (cur[0], cur[1]))])
        lbu, ubu, path = relaxation.lbu, relaxation.ubu, relaxation.path
    if settings.discretization == "thesis" and not vehicle.has_velocity_state:
        raise ScenarioError("the thesis discretization needs a motorboat or sailboat", "ocp.discretization",
                            scenario.source)
    if settings.discretization == "thesis" and not planner.steady:
        raise ScenarioError("the thesis discretization integrates a steady parabolic stream in closed form",
                            "ocp.discretization", scenario.source)
    if settings.discretization == "thesis":  # the acceleration rows of the (relaxed) dynamics, held
        xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        accel = ca.Function("accel", [xs, us], [dynamics(xs, us, 0.0)[2:4]])
        step = thesis_step(scenario, accel, nu, scale)
    else:
        step = step_function(dynamics, settings.substeps, "planner_rk4")
    lbx, ubx = grid_bounds(planner.planner_grids, nx)  # the plan stays on the data it plans with
    if settings.banks and scenario.width is not None:
        lbx[1], ubx[1] = max(lbx[1], 0.0), min(ubx[1], scenario.width)
    nlp = MultipleShooting(step, nx, nu, settings.nodes, lbu=lbu, ubu=ubu, lbx=lbx, ubx=ubx, path=path,
                           t_max=settings.t_f_max, solver=settings.solver, max_iter=settings.max_iter,
                           tol=settings.tol, free_terminal=(0,) if settings.free_final_x else (),
                           state_path=path_constraints(scenario.islands, step), symbolic=symbolic,
                           solver_options=solver_options)
    return OCPProblem(scenario, model, planner, step, nlp, time.perf_counter() - tic, settings, relaxation)


# ---------------------------------------------------------------- solving

#: multi-start: guesses are solved on a grid of at most this many intervals, and
#: this many of the best coarse optima are refined on the full grid
COARSE_NODES = 8
REFINE = 2


def check_current_speed(model: Model, points) -> None:
    """A current faster than ``mission.max_speed`` on the straight line from the start to
    the goal is bad input: no boat here goes that fast, and the NLP's scaling breaks
    (fatrop was seen never to return on v = 1e6 x)."""
    sc = model.scenario
    uv = np.asarray(model.current(np.asarray(points, float), 0.0))
    speed = np.hypot(uv[0], uv[1])
    k = int(np.argmax(speed))
    if speed[k] > sc.mission.max_speed:
        p = np.asarray(points, float)[:, k]
        raise ScenarioError(f"the current is {speed[k]:.3g} m/s at ({p[0]:.6g}, {p[1]:.6g}) m on the straight line from "
                            f"the start to the goal, faster than mission.max_speed ({sc.mission.max_speed:g} m/s)",
                            "stream", sc.source)


def coarse_problem(problem: OCPProblem) -> OCPProblem:
    """The same OCP on a coarse grid (same integration step length), built once.

    Coarse grids have far fewer local optima: the fine grid's extra ones are
    isolated intervals where the sail luffs at its bound.  Refining the best
    coarse optima is how the default solve finds the best fine optimum.
    """
    if problem.coarse is None:
        s = asdict(problem.settings)
        nodes = max(6, min(COARSE_NODES, s["nodes"] // 3))
        s["substeps"] = min(100, max(1, math.ceil(s["substeps"] * s["nodes"] / nodes)))
        s["nodes"] = nodes
        problem.coarse = build_ocp(problem.scenario, relaxed=problem.relaxation is not None, **s)
    return problem.coarse


def relaxed_problem(problem: OCPProblem) -> OCPProblem | None:
    """The OCP over the convexified control set (built once), or None."""
    if problem.relaxed is None:
        sc = problem.scenario
        if sc.vehicle.relaxation(sc.wind) is None:
            return None
        s = asdict(problem.settings)
        # SQP needs a good start itself, so IPOPT solves its seed
        s["solver"] = "ipopt" if s["solver"] == "sqpmethod" else s["solver"]
        problem.relaxed = build_ocp(sc, relaxed=True, **s)
    return problem.relaxed


def strategy(problem: OCPProblem) -> str:
    """The initial-guess strategy: ``ocp.initial_guess``, with "auto" meaning
    "relaxed" for vehicles with a control relaxation and "line" otherwise."""
    choice = problem.settings.initial_guess
    if problem.relaxation is not None:
        return "line"  # a relaxed problem is its own seed
    if choice == "auto":
        sc = problem.scenario
        return "relaxed" if sc.vehicle.relaxation(sc.wind) is not None else "line"
    return choice


def solve_problem(problem: OCPProblem, starts: int | None = None, w0=None, lam=None, warm=False):
    """Solve from ``w0`` (and duals ``lam`` = (lam_w, lam_g)), or by the problem's
    initial-guess strategy; returns (best Solution, list of all Solutions).

    - "relaxed": ``starts`` straight-line guesses (final times spread about the
      heuristic) solve the convexified OCP; its best optimum, mapped back to the
      vehicle's controls, seeds the original OCP.  The relaxed problem has far
      fewer local optima, and its optimum lies on the original control set.
    - "line": ``starts = 1`` is one cold solve from the default straight-line
      guess; more starts are solved on a coarse grid and the ``REFINE`` best
      coarse optima are refined on the full grid.
    - "apf": the APF rollout, resampled onto the grid, seeds one solve.
    - "time_to_go": the characteristic path of the time-to-go field, resampled onto the
      grid, seeds one solve (the heading boat, the motorboat); a sailboat's path seeds one
      relaxed solve, whose optimum seeds the original, as "relaxed" does.
    """
    p = problem.parameters()
    if w0 is not None:
        lam_w, lam_g = lam if lam is not None else (None, None)
        sol = problem.nlp.solve(p, w0, lam_w, lam_g, warm=warm)
        sol.extra["guess"] = "given"
        return sol, [sol]
    n = problem.settings.starts if starts is None else starts
    how = strategy(problem)
    if how == "relaxed":
        seed, best, sols = relaxed_seed(problem, n)
        sol = problem.nlp.solve(p, seed, seeded=True)
        sol.extra["guess"] = f"from the relaxed optimum (t_f {best.t_f:.4f})"
        sols.append(sol)
        if sol.success or not best.success:
            return sol, sols
        how, n = "line", max(n, 2)  # the mapped seed failed: fall back to multi-start
    sc = problem.scenario
    if how == "time_to_go" and sc.vehicle.has_velocity_state and sc.vehicle.relaxation(sc.wind) is not None:
        # the field is a speed reduction for these: its path, not its times, seeds the relaxed OCP
        relaxed = relaxed_problem(problem)
        guess, label = time_to_go_guess(relaxed)
        best = relaxed.nlp.solve(p, guess)
        best.extra["guess"] = f"relaxed: {label}"
        controls = sc.vehicle.relaxation(sc.wind).to_controls(best.controls)
        sol = problem.nlp.solve(p, problem.nlp.pack(best.states, controls, best.t_f), seeded=True)
        sol.extra["guess"] = f"from the relaxed optimum (t_f {best.t_f:.4f}) seeded by the {label}"
        return sol, [best, sol]
    if how in ("apf", "time_to_go"):
        guess, label = (apf_guess(problem), "APF rollout") if how == "apf" else time_to_go_guess(problem)
        sol = problem.nlp.solve(p, guess)
        sol.extra["guess"] = label
        return sol, [sol]
    if n == 1 or problem.nodes <= 10:
        sols = _solve_guesses(problem, p, guesses(problem, n))
        return _best(sols), sols
    coarse = coarse_problem(problem)
    sols = _solve_guesses(coarse, p, guesses(coarse, n), f"coarse N={coarse.nodes}: ")
    ranked = sorted((s for s in sols if s.success), key=lambda s: s.t_f) or sols
    refined = []
    for s in ranked[:REFINE]:
        sol = problem.nlp.solve(p, problem.nlp.pack(*interpolate_solution(s, problem.nodes)))
        sol.extra["guess"] = f"refined from {s.extra['guess']} (t_f {s.t_f:.4f})"
        refined.append(sol)
    return _best(refined), sols + refined


def relaxed_seed(problem: OCPProblem, starts: int):
    """(w0, best relaxed Solution, all relaxed Solutions): the convexified OCP solved
    from ``starts`` guesses, its best optimum mapped back to the vehicle's controls
    on ``problem``'s grid, as a start for the original OCP."""
    relaxed = relaxed_problem(problem)
    sols = _solve_guesses(relaxed, problem.parameters(), guesses(relaxed, starts), "relaxed: ", agree=True)
    best = _best(sols)
    controls = problem.scenario.vehicle.relaxation(problem.scenario.wind).to_controls(best.controls)
    return problem.nlp.pack(best.states, controls, best.t_f), best, sols


#: the relaxed multi-start stops when two successful starts reach the same t_f to this (relative)
AGREE_RTOL = 1e-6


def _solve_guesses(problem: OCPProblem, p, guesses_list, prefix="", agree=False):
    """Solve from each guess; with ``agree``, stop once two successful solves reach the
    same t_f (to AGREE_RTOL): the convexified problem has few local optima."""
    sols = []
    for label, guess in guesses_list:
        sol = problem.nlp.solve(p, guess)
        sol.extra["guess"] = prefix + label
        sols.append(sol)
        if agree and sol.success and any(s is not sol and s.success and
                                         abs(s.t_f - sol.t_f) <= AGREE_RTOL * abs(sol.t_f) for s in sols):
            break
    return sols


def seed_build_s(problem: OCPProblem) -> float:
    """Build time of the NLPs the default solve adds (relaxed seed, coarse grid) and of
    the solver instances built on first use."""
    return problem.nlp.solver_build_s + sum(q.build_s + q.nlp.solver_build_s
                                            for q in (problem.relaxed, problem.coarse) if q is not None)


def _best(sols):
    ok = [s for s in sols if s.success]
    return min(ok, key=lambda s: s.t_f) if ok else min(sols, key=lambda s: s.max_violation)


def propagate(model: Model, x0, controls, t_f, substeps=CHECK_SUBSTEPS, step=None):
    """Apply the piecewise-constant controls open loop to the true plant (or to ``step``)."""
    N = len(controls)
    dt = t_f / N
    if step is None:
        step = step_function(model.dynamics, substeps, "check_rk4")
    return rollout(step, x0, controls, dt)


def run_ocp(scenario, progress=None, starts=None, **options) -> "Result":
    """``solve(scenario, "ocp")``: build once, multi-start, and report the best optimum."""
    if options:
        raise ScenarioError(f"unknown option(s) for method ocp: {', '.join(sorted(options))}", source="<python>")
    if starts is not None:
        starts = integer(starts, "starts", lo=1, hi=64)
    problem = build_ocp(scenario)
    best, sols = solve_problem(problem, starts=starts)
    return ocp_result(problem, best, sols)


def ocp_result(problem: OCPProblem, best: Solution, sols) -> "Result":
    sc, settings, model = problem.scenario, problem.settings, problem.model
    N = problem.nodes
    t = np.linspace(0.0, best.t_f, N + 1)
    x0 = initial_state(sc)
    truth = propagate(model, x0, best.controls, best.t_f)
    goal = goal_state(sc)
    miss = truth[-1][:2] - goal[:2]
    if settings.free_final_x:  # only the far bank's y is a target
        miss = miss[1:]
    check = {"final_state": truth[-1].tolist(),
             "position_error": float(np.linalg.norm(miss)),
             "integrator": f"RK4, {CHECK_SUBSTEPS} substeps per interval, true current"}
    if sc.vehicle.has_velocity_state:
        check["velocity_error"] = float(np.linalg.norm(truth[-1][2:4] - goal[2:4]))
    knows = settings.knowledge_scale if sc.planner_current is None else -1.0  # a forecast is not the truth
    if not best.success:
        status = "infeasible" if "nfeasible" in best.return_status else "not_converged"
        message = f"solver: {best.return_status}"
    else:
        status, message = None, ""
    if knows == 1.0 and settings.discretization == "rk4":
        states = best.states  # the plan is the trajectory
        status = status or "converged"
        message = message or f"solver: {best.return_status}"
    else:
        states = truth  # what happens in the true stream when the plan is applied open loop
        if settings.discretization == "thesis" and knows == 1.0:
            states = best.states
            status = status or "converged"
            message = message or (f"solver: {best.return_status}; on the true plant the plan ends "
                                  f"{check['position_error']:.2f} m from the goal (the thesis discretization's model "
                                  "is not the stream)")
    controls, control_t = best.controls, np.linspace(0.0, best.t_f, len(best.controls) + 1)
    ended = "plan"
    contact = first_contact(sc, np.asarray(states)[:, :2].T)  # a plan that leaves the river (ocp.banks = false)
    if contact is not None and states is best.states and best.success:
        k, s = contact.segment, contact.fraction
        end = states[k] + s * (states[k + 1] - states[k])
        if contact.kind == "bank":
            end[1] = contact.bank_y
        states, t = np.vstack([states[:k + 1], end]), np.append(t[:k + 1], t[k] + s * (t[k + 1] - t[k]))
        controls, control_t = controls[:k + 1], t
        status = "hit_bank" if contact.kind == "bank" else "collision"
        message = f"the plan reaches {'a bank' if contact.kind == 'bank' else 'an island'} at t = {t[-1]:.3f} s"
    off_grid = left_grids(model.grids, np.asarray(states)[:, :2].T, t)[0] >= 0 if model.grids else False
    if not (knows == 1.0 or settings.discretization == "thesis") or not best.success or off_grid:
        # the propagated OCP, and any plan whose solve failed (its states need not satisfy the model,
        # nor start at the start): the plan's controls open loop on the true plant, which ends the run
        # at the finish line, a bank or an island (or, a plan that leaves the true field's data, there)
        roll = simulate(model, OpenLoop(best.controls, best.t_f / N, PROPAGATE_SPLIT), t_max=best.t_f)
        t, states, controls, control_t, ended = roll.t, roll.states, roll.controls, roll.t, roll.ended
        if ended in ENDINGS:
            status, message = None, roll.detail
    extra = {"open_loop_check": check,
             "plan": {"t_f": best.t_f, "x": best.states[:, 0].tolist(), "y": best.states[:, 1].tolist()},
             "resimulated": {"x": truth[:, 0].tolist(), "y": truth[:, 1].tolist()},  # the plan on the plant
             "starts": [{"guess": s.extra.get("guess", "given"), "t_f": s.t_f, "success": s.success,
                         "iterations": s.iterations, "solve_s": s.solve_s, "status": s.return_status}
                        for s in sols],
             "solver": settings.solver}
    solve_s = sum(s.solve_s for s in sols)
    res = build_result("ocp", model, t, states, controls, control_t,
                       build_s=problem.build_s + seed_build_s(problem),
                       solve_s=solve_s, step_times=[], iterations=sum(s.iterations for s in sols),
                       ended=ended, settings={"ocp": asdict(settings)}, extra=extra, status=status,
                       message=message)
    res.compute.steps = len(sols)
    res.compute.per_step_median_s = float(np.median([s.solve_s for s in sols]))
    res.compute.per_step_max_s = float(np.max([s.solve_s for s in sols]))
    return res


class OpenLoop(Law):
    """Piecewise-constant controls played open loop, each interval of ``interval`` [s]
    in ``split`` holds (so the plant integrates it with split x RK4_SUBSTEPS steps)."""

    def __init__(self, controls, interval: float, split: int = 1):
        self.controls, self.split = np.asarray(controls, float), split
        self.hold = interval / split
        self.calls = 0

    def __call__(self, t, x):
        k = min(self.calls // self.split, len(self.controls) - 1)
        self.calls += 1
        return self.controls[k]
