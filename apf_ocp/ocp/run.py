"""``solve(scenario, "ocp")``: the minimum-time OCP built, solved from its starts, and reported
as a Result (the plan, or the plan played open loop on the true plant)."""
from __future__ import annotations

from dataclasses import asdict

import numpy as np

from ..checks import integer
from ..model.discretization import step_function
from ..errors import ScenarioError
from ..world.islands import blocked
from .initial_guess import rollout
from ..model.model import Model
from .problem import CHECK_SUBSTEPS, PROPAGATE_SPLIT, OCPProblem, build_ocp
from .search import seed_build_s, solve_problem
from ..sim.contact import onto_banks
from ..sim.results import Result
from ..sim.simulate import ENDINGS, Law, arrives_too_fast, build_result, goal_state, initial_state, simulate
from ..model.nlp_solvers import Solution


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
    """The Result of an OCP solve, judged as every closed loop is judged (docs/api.md#statuses):
    the plan's controls are re-simulated on the true plant (RK4, ``PROPAGATE_SPLIT`` x 8
    substeps an interval, contact tested on those substeps' chords, not on chords between
    nodes).  A plan that meets a bank or an island there is ``hit_bank`` / ``collision``; one
    that ends beyond ``goal_tol`` of the goal, or at a ground velocity beyond ``speed_tol`` of
    ``mission.goal_velocity``, is ``not_converged``.  Only a plan whose re-simulation arrives is
    reported as the plan; otherwise the re-simulated run is the trajectory."""
    sc, settings, model = problem.scenario, problem.settings, problem.model
    mission = sc.mission
    N = problem.nodes
    x0 = initial_state(sc)
    truth = propagate(model, x0, best.controls, best.t_f)
    goal = goal_state(sc)
    miss = truth[-1][:2] - goal[:2]
    if settings.free_final_x:  # only the far bank's y is a target
        miss = miss[1:]
    ground = np.asarray(model.ground_velocity(truth[-1], best.controls[-1], best.t_f)).ravel()
    check = {"final_state": truth[-1].tolist(),
             "position_error": float(np.linalg.norm(miss)),
             "ground_speed_error": float(np.linalg.norm(ground - np.asarray(mission.goal_velocity))),
             "integrator": f"RK4, {CHECK_SUBSTEPS} substeps per interval, true current"}
    knows = settings.knowledge_scale if sc.planner_current is None else -1.0  # a forecast is not the truth
    plan_is_model = knows == 1.0 and settings.discretization == "rk4"
    roll = simulate(model, OpenLoop(best.controls, best.t_f / N, PROPAGATE_SPLIT), t_max=best.t_f)
    if roll.ended == "interrupted":  # Ctrl-C: no guess, no result
        raise KeyboardInterrupt
    # arrived: at the plan's end (t_f) on the plant, or where the plant's replay ended it (the
    # finish line, the goal): either is an arrival by the one rule, and when neither is, the
    # re-simulated run reports not_converged with its reasons
    arrived = (check["position_error"] <= mission.goal_tol and not arrives_too_fast(sc, check["ground_speed_error"])
               or _arrived(sc, model, roll, settings.free_final_x))
    status, message, prefix = None, "", ""
    if not best.success:
        status = "infeasible" if "nfeasible" in best.return_status else "not_converged"
        message = f"solver: {best.return_status}"
        why = blocked(sc, mission.island_margin) if sc.islands else None
        if why:
            status, message = "infeasible", f"{why} (solver: {best.return_status})"
    thesis_plan = best.success and knows == 1.0 and settings.discretization == "thesis"
    if (best.success and plan_is_model and roll.ended not in ENDINGS and arrived) or thesis_plan:
        # the plan is the trajectory: the model's own, or Listing B.6's recursion (thesis)
        # (a node within BANK_TOL past a bank, where the NLP's bound holds to its tolerance, is on it)
        t, states, controls = np.linspace(0.0, best.t_f, N + 1), onto_banks(best.states, sc.width), best.controls
        control_t, ended = t, "plan"
        status, message = "converged", f"solver: {best.return_status}"
        if thesis_plan and (roll.ended in ENDINGS or not arrived):
            status = roll.ended if roll.ended in ENDINGS else "not_converged"
            message = (f"solver: {best.return_status}; the thesis discretization's model is not the stream: its "
                       "plan, re-simulated on the true plant, " + (roll.detail if roll.ended in ENDINGS else
                       f"ends {check['position_error']:.3g} m from the goal (goal_tol {mission.goal_tol:g} m) "
                       f"at {check['ground_speed_error']:.3g} m/s from mission.goal_velocity (speed_tol "
                       f"{mission.speed_tol:g} m/s)"))
    else:
        # what happens in the true stream when the plan is played open loop: the propagated
        # OCP, a failed solve (its states need not satisfy the model), a thesis-discretized
        # plan, a plan that meets a bank or an island or misses the goal on the true plant
        t, states, controls, control_t = roll.t, roll.states, roll.controls, roll.t
        ended = roll.ended if roll.ended != "t_max" else "plan"
        if not best.success:
            if roll.ended in ENDINGS:
                message += f"; its controls played on the true plant: {roll.detail}"
        elif roll.ended in ENDINGS:
            status, message = None, f"the plan, re-simulated on the true plant: {roll.detail}"
            if roll.ended == "collision" and problem.nodes < 4 * len(sc.islands) + 30:
                message += " (more intervals, ocp.nodes, let the plan follow the shore)"
        else:  # the re-simulated run is the trajectory, and judged as a closed loop's is
            prefix = "the plan, re-simulated on the true plant, does not arrive"
    extra = {"open_loop_check": check,
             "plan": {"t_f": best.t_f, "x": best.states[:, 0].tolist(), "y": best.states[:, 1].tolist()},
             "resimulated": {"x": truth[:, 0].tolist(), "y": truth[:, 1].tolist(),  # the plan on the plant,
                             "ended": roll.ended},  # at the nodes; how its replay on the plant ended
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
    if prefix and res.status == "not_converged":
        res.message = f"{prefix}: {res.message}"
    elif prefix:
        res.message = f"solver: {best.return_status}"
    res.compute.steps = len(sols)
    res.compute.per_step_median_s = float(np.median([s.solve_s for s in sols]))
    res.compute.per_step_max_s = float(np.max([s.solve_s for s in sols]))
    return res


def _arrived(sc, model, roll, free_final_x: bool) -> bool:
    """The one arrival rule on the re-simulated run's end (its last state, where the plant
    ended it: the plan's t_f, the finish line or the goal): within goal_tol of the goal
    (with ``ocp.free_final_x``, in y only) and not too fast over the ground."""
    end, mission = roll.states[-1], sc.mission
    miss = end[:2] - np.asarray(sc.goal, float)
    if free_final_x:
        miss = miss[1:]
    u = roll.controls[-1] if len(roll.controls) else np.zeros(model.nu)
    ground = np.asarray(model.ground_velocity(end, u, roll.t[-1])).ravel()
    return (float(np.linalg.norm(miss)) <= mission.goal_tol
            and not arrives_too_fast(sc, float(np.linalg.norm(ground - np.asarray(mission.goal_velocity)))))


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
