"""``solve(scenario, "ocp")``: the minimum-time OCP built, solved from its starts, and reported
as a Result (the plan, or the plan played open loop on the true plant)."""
from __future__ import annotations

from dataclasses import asdict

import numpy as np

from .checks import integer
from .contact import first_contact
from .discretization import step_function
from .domain import left_grids
from .errors import ScenarioError
from .initial_guess import rollout
from .model import Model
from .ocp_problem import CHECK_SUBSTEPS, PROPAGATE_SPLIT, OCPProblem, build_ocp
from .ocp_search import seed_build_s, solve_problem
from .results import Result
from .simulate import ENDINGS, Law, build_result, goal_state, initial_state, simulate
from .transcription import Solution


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
