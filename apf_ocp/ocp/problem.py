"""The minimum-time OCP's problem (Eq. 3.8): the NLP built on the compiled model, and the
relaxed and coarse NLPs that seed it (:func:`build_ocp`).  :mod:`apf_ocp.ocp` is the public face.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, replace

import casadi as ca
import numpy as np

from ..model.discretization import step_function, thesis_step
from ..world.domain import check_current, grid_bounds
from ..errors import ScenarioError
from ..world.islands import check_margin, path_constraints
from ..model.model import Model, compile_model, ground_frame
from ..sim.simulate import goal_state, initial_state
from ..model.transcription import MultipleShooting

#: RK4 substeps per interval for the open-loop check on the true plant
CHECK_SUBSTEPS = 50
#: holds per interval when the propagated OCP plays its plan on the plant (7 x 8 RK4 substeps)
PROPAGATE_SPLIT = 7
#: from this many nodes an OCP takes over ~2 s to build (motorboat: 3.3 s at 500), and build_ocp logs a line
BUILD_NOTICE_NODES = 300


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
    as keyword arguments of :class:`~apf_ocp.scenario.settings.OCPSettings`).  ``symbolic``
    ("SX" or "MX", default ``ocp.transcription``): "MX" calls one mapped stage
    Function for all intervals (fast builds, small generated C);
    ``solver_options`` are passed to the NLP solver.

    ``relaxed`` builds the same OCP over the vehicle's convexified control set
    (:meth:`~apf_ocp.world.vehicles.Vehicle.relaxation`) instead.
    """
    settings = replace(scenario.ocp, **overrides) if overrides else scenario.ocp
    if settings.nodes >= BUILD_NOTICE_NODES:  # seconds to a minute: say so (the CLI shows this log on stderr)
        logging.getLogger("apf_ocp").info(f"  ... building the {'relaxed ' * relaxed}OCP: {settings.nodes} nodes")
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
    margin = scenario.mission.island_margin
    for key, point in (("mission.start", scenario.start), ("mission.goal", scenario.goal)):
        check_margin(scenario.islands, point, key, margin, scenario.source)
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
                           state_path=path_constraints(scenario.islands, step, margin=margin), symbolic=symbolic,
                           solver_options=solver_options,
                           terminal_map=ground_frame(planner, nx) if vehicle.has_velocity_state else None)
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
