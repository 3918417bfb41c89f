"""What each method exports to C: its CasADi Functions and the constants its C runtime needs.

An :class:`Export` has two sets of Functions, generated to two C files:

- ``law``: what runs on the vehicle's computer (the guidance law's step; for
  the hybrid the RH update Function, with the warm-start shift, the solve and
  the KKT check inside, and the APF law for the fallback; with ``hybrid.scheme =
  "rti"`` also the RTI's preparation and feedback, with the time-to-go terminal
  ``time_left`` and the capture OCP's update (capture_export.py), with
  ``hybrid.rate_limit`` the applied control's map; for the OCP the minimum-time
  solve from a start);
- ``plant``: the true plant's step, ground velocity and limits, for the
  closed-loop harness (``main.c``) only.

The Functions are the ones the Python laws call (the same objects, renamed
for C), so the C closed loop computes what Python computes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from ..guidance.apf import FLAGS, MEMORY, APFGuidance, initial_memory
from ..guidance.continuous import ContinuousGuidance
from ..guidance.hybrid import RESCUE_WITHIN, HybridGuidance
from ..guidance.rh_update import KKT_DUAL_TOL, KKT_PRIMAL_TOL
from ..model.model import RK4_SUBSTEPS, compile_model
from ..ocp import PROPAGATE_SPLIT, build_ocp, relaxed_seed, solve_problem, strategy
from ..ocp.initial_guess import detour_guesses, guesses
from ..sim.simulate import LIMIT_TOL, MAX_STEPS, initial_state
from ..sim.contact import BANK_TOL
from .capture_export import (applied_control_function, capture_feedback_function, capture_prepare_function,
                             capture_update_function, time_left_function)

METHODS = ("apf", "continuous", "hybrid", "ocp")
METHOD_IDS = {name: i for i, name in enumerate(METHODS)}
SOLVERS = ("fatrop", "sqpmethod")


@dataclass
class Export:
    """The Functions and constants of one method's export (see the module docstring)."""
    method: str
    law: dict
    plant: dict
    constants: dict = field(default_factory=dict)
    arrays: dict = field(default_factory=dict)
    libraries: tuple = ()        # what the law links beyond libc and libm
    notes: dict = field(default_factory=dict)


def renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under another name (a top-level name in the generated C)."""
    if fn.name() == name:
        return fn
    sym = ca.SX.sym if fn.is_a("SXFunction") else ca.MX.sym
    args = [sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    return ca.Function(name, args, fn.call(args), fn.name_in(), fn.name_out())


def plant_functions(model) -> dict:
    """The true plant for the harness: its step with the RK4 substep positions, its
    step alone (for the contact roots), the ground velocity and the vehicle's limits."""
    sc = model.scenario
    u = ca.SX.sym("command", model.nu)
    applied, ratio = sc.vehicle.limits(u, sc.wind)
    return {"plant_step_path": renamed(model.step_path, "plant_step_path"),
            "plant_step": renamed(model.step, "plant_step"),
            "plant_velocity": renamed(model.ground_velocity, "plant_velocity"),
            "plant_limits": ca.Function("plant_limits", [u], [applied, ratio], ["command"], ["u", "ratio"])}


def mission_constants(scenario) -> tuple[dict, dict]:
    """The end rules of :func:`apf_ocp.sim.simulate.simulate`, as C constants."""
    m = scenario.mission
    islands = scenario.islands
    consts = {"T_MAX": m.t_max, "FINISH_LINE": int(m.finish == "line"), "FINISH_TOL": m.finish_tol,
              "GOAL_TOL": m.goal_tol, "SPEED_TOL": m.speed_tol, "MAX_SPEED": m.max_speed,
              "START_Y": scenario.start[1], "HAS_WIDTH": int(scenario.width is not None),
              "WIDTH": scenario.width if scenario.width is not None else 0.0, "BANK_TOL": BANK_TOL,
              "LIMIT_TOL": LIMIT_TOL, "MAX_STEPS": MAX_STEPS, "SUBSTEPS": RK4_SUBSTEPS,
              "N_ISLANDS": len(islands)}
    arrays = {"GOAL": list(scenario.goal), "GOAL_VELOCITY": list(m.goal_velocity), "X0": list(initial_state(scenario)),
              "ISLAND_CENTER": [c for i in islands for c in i.center] or [0.0],
              "ISLAND_MATRIX": [v for i in islands for v in np.asarray(i.matrix, float).ravel()] or [0.0]}
    return consts, arrays


def apf_law_constants(law: APFGuidance) -> tuple[dict, dict]:
    return ({"APF_DT": law.dt, "APF_NMEM": len(MEMORY), "APF_NFLAGS": len(FLAGS)},
            {"APF_MEMORY0": list(initial_memory())})


def check_solver(solver: str, key: str, source) -> None:
    if solver not in SOLVERS:
        raise ScenarioError(f"the generated RH and OCP solvers are {', '.join(SOLVERS)}, not {solver!r} "
                            "(IPOPT does not generate self-contained C)", key, source)


def export(scenario, method: str, solver: str = "fatrop", qpsol: str = "qrqp") -> Export:
    """The :class:`Export` of ``method`` on ``scenario`` with the RH/OCP ``solver``."""
    if method not in METHODS:
        raise ScenarioError(f"unknown method {method!r} for code generation; available: {', '.join(METHODS)}",
                            "--method", "<codegen>")
    if not scenario.vehicle.has_velocity_state:
        raise ScenarioError(f"code generation covers the motorboat and the sailboat, not {scenario.vehicle.kind}",
                            "vehicle.type", scenario.source)
    plant = compile_model(scenario)
    consts, arrays = mission_constants(scenario)
    consts.update(METHOD=METHOD_IDS[method], NX=plant.nx, NU=plant.nu, STOPS_AT_GOAL=0,
                  FINISH_GOAL=int(scenario.mission.finish == "goal"))
    out = Export(method, {}, plant_functions(plant), consts, arrays)
    builders = {"apf": _apf, "continuous": _continuous, "hybrid": _hybrid, "ocp": _ocp}
    builders[method](scenario, plant, out, solver, qpsol)
    return out


def _apf(scenario, plant, out, solver, qpsol):
    law = APFGuidance(plant)
    out.law["apf_law"] = renamed(law.function, "apf_law")
    c, a = apf_law_constants(law)
    out.constants.update(c, HOLD=law.dt)
    out.arrays.update(a)


def _continuous(scenario, plant, out, solver, qpsol):
    law = ContinuousGuidance(scenario)
    out.law["continuous_control"] = renamed(law.fn, "continuous_control")
    out.constants.update(HOLD=law.hold, ACCEL_LIMIT=law.limit if math.isfinite(law.limit) else -1.0)


def _hybrid(scenario, plant, out, solver, qpsol):
    hyb = scenario.hybrid
    check_solver(solver, "hybrid.solver", scenario.source)
    if hyb.formulation != "sound":
        raise ScenarioError('code generation exports the "sound" formulation (the thesis one cold-starts IPOPT '
                            "every step, which is what it studies)", "hybrid.formulation", scenario.source)
    sc = scenario.replace(hybrid=replace(hyb, solver=solver, qpsol=qpsol, backend="casadi"))
    law = HybridGuidance(sc)
    rh = law.rh
    out.law["rh_update"] = renamed(rh.function, "rh_update")
    out.law["apf_law"] = renamed(law.apf.function, "apf_law")
    c, a = apf_law_constants(law.apf)
    out.constants.update(c, NW=rh.nlp.nw, NG=rh.nlp.ng, APPLIED=hyb.applied, HYBRID_DT=hyb.dt,
                         HYBRID_STEP=hyb.step, FALLBACK_STEPS=max(1, int(round(hyb.step / scenario.apf.dt))),
                         TIME_BUDGET_S=hyb.time_budget_s, KKT_PRIMAL_TOL=KKT_PRIMAL_TOL,
                         KKT_DUAL_TOL=KKT_DUAL_TOL, HOLD=hyb.dt, STOPS_AT_GOAL=1)
    out.arrays.update(a)
    out.libraries = _solver_libraries(solver, qpsol)
    out.notes["rh_nlp"] = {"nw": rh.nlp.nw, "ng": rh.nlp.ng, "nodes": rh.nlp.N, "solver": solver,
                           "qpsol": qpsol if solver == "sqpmethod" else None}
    if rh.rti is not None:  # hybrid.scheme = "rti": one SQP step on rti.qpsol per warm update
        out.law["rti_prepare"] = renamed(rh.rti_prepare, "rti_prepare")    # right after a plan
        out.law["rti_feedback"] = renamed(rh.rti_feedback, "rti_feedback")  # at the next measurement
        prepared = rh.rti.prepare
        out.constants.update(RTI=1, RTI_NMAT=prepared.sparsity_out(0).nnz(), RTI_NVEC=prepared.sparsity_out(1).nnz())
        out.notes["rh_nlp"]["rti_qpsol"] = rh.rti.qpsol
        if rh.rti.qpsol == "hpipm":  # generated C calling libhpipm (patched: codegen/c_patches.py)
            out.libraries = tuple(lib for lib in out.libraries if lib != "blasfeo") + ("hpipm", "blasfeo")
        elif rh.rti.qpsol != qpsol:
            out.libraries += _solver_libraries("sqpmethod", rh.rti.qpsol)
    if rh.capture is not None:  # hybrid.terminal = "time_to_go": the end game (codegen/capture_export.py)
        out.law["time_left"] = time_left_function(rh)
        out.law["capture_update"] = capture_update_function(sc, rh)
        out.law["rh_guess"] = renamed(rh.guess, "rh_guess")  # a rescue's plan after a cold failure
        cap = rh.capture.nlp
        out.constants.update(CAPTURE=1, CAPTURE_NW=cap.nw, CAPTURE_NG=cap.ng, CAPTURE_NODES=cap.N,
                             CAPTURE_WITHIN_S=rh.capture.within, CAPTURE_RESCUE_S=RESCUE_WITHIN * rh.capture.t_max,
                             CAPTURE_U0=cap.u_slice(0).start, CAPTURE_USTRIDE=cap.u_slice(1).start - cap.u_slice(0).start)
        if rh.capture.rti is not None:  # its RTI steps after the first capture plan (Capture.rti_step)
            out.law["capture_prepare"] = capture_prepare_function(rh)
            out.law["capture_feedback"] = capture_feedback_function(sc, rh)
            prepared = rh.capture.rti.prepare
            out.constants.update(CAPTURE_RTI=1, CAPTURE_NMAT=prepared.sparsity_out(0).nnz(),
                                 CAPTURE_NVEC=prepared.sparsity_out(1).nnz())
            if rh.capture.rti.qpsol == "hpipm" and "hpipm" not in out.libraries:
                out.libraries = tuple(lib for lib in out.libraries if lib != "blasfeo") + ("hpipm", "blasfeo")
        if "fatrop" not in out.libraries:
            out.libraries = ("fatrop",) + tuple(lib for lib in out.libraries if lib != "blasfeo") + ("blasfeo",)
        out.notes["capture_nlp"] = {"nw": cap.nw, "ng": cap.ng, "nodes": cap.N, "solver": "fatrop"}
    n_prev = getattr(rh.nlp, "n_prev", 0)
    if n_prev:  # hybrid.rate_limit: the control applied last is the next plan's u_{-1}, in the NLP's controls
        out.law["applied_control"] = applied_control_function(rh)
        out.constants.update(N_PREV=n_prev, PREV_START=rh.nlp.previous_slice(hyb.applied).start,
                             RH_U0=rh.nlp.u_slice(0).start, RH_USTRIDE=rh.nlp.u_slice(1).start - rh.nlp.u_slice(0).start)


def _solver_libraries(solver, qpsol) -> tuple:
    if solver == "fatrop":
        return ("fatrop", "blasfeo")
    return {"qrqp": (), "daqp": ("daqpstat",), "osqp": ("osqpstatic",)}[qpsol]


def _ocp(scenario, plant, out, solver, qpsol):
    check_solver(solver, "ocp.solver", scenario.source)
    problem = build_ocp(scenario, solver=solver, symbolic="MX", solver_options=_ocp_qp_options(solver, qpsol))
    nlp = problem.nlp
    x0 = ca.MX.sym("x0", plant.nx)
    w0 = ca.MX.sym("w0", nlp.nw)
    goal = ca.DM(problem.parameters()[plant.nx:])
    p = ca.vertcat(x0, goal)
    sol = nlp.solver(x0=nlp.with_initial_state(w0, x0), p=p, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
    w = sol["x"]
    viol, dual = nlp.kkt_function()(w, p, sol["lam_x"], sol["lam_g"])
    finite = ca.logic_and(ca.fabs(ca.sum1(w)) < ca.inf, ca.fabs(dual) < ca.inf)
    ok = ca.logic_and(finite, ca.logic_and(viol <= KKT_PRIMAL_TOL, dual <= KKT_DUAL_TOL))
    states = ca.horzcat(*[w[nlp.x_slice(k)] for k in range(nlp.N + 1)])
    controls = ca.horzcat(*[w[nlp.u_slice(k)] for k in range(nlp.N)])
    t_f = w[nlp.x_slice(0).stop]
    out.law["ocp_plan"] = ca.Function("ocp_plan", [x0, w0], [t_f, states, controls, ok, viol, dual],
                                      ["x0", "w0"], ["t_f", "states", "controls", "ok", "primal_violation",
                                                     "dual_residual"])
    label, guess = default_guess(problem)
    out.constants.update(NW=nlp.nw, NODES=nlp.N, SPLIT=PROPAGATE_SPLIT, KKT_PRIMAL_TOL=KKT_PRIMAL_TOL,
                         KKT_DUAL_TOL=KKT_DUAL_TOL, HOLD=0.0)
    out.arrays["W0"] = list(map(float, guess))
    out.libraries = _solver_libraries(solver, qpsol)
    out.notes["ocp_nlp"] = {"nw": nlp.nw, "ng": nlp.ng, "nodes": nlp.N, "solver": solver, "guess": label}
    out.notes["problem"] = problem


def default_guess(problem) -> tuple[str, np.ndarray]:
    """The start the generated OCP solves from (baked into the C): the convexified
    OCP's optimum mapped back (vehicles with a control relaxation, as Python's
    default solve), else the default straight-line guess.  With islands on the way, the
    seed of the optimum that Python's default search keeps (so C reaches the same one)."""
    if problem.scenario.islands and detour_guesses(problem):
        best, _ = solve_problem(build_ocp(problem.scenario))  # Python's own search (IPOPT), as `solve` runs it
        if "w0" in best.extra:  # the same stage-wise layout of w as the export's NLP
            return f"{best.extra['guess']}, the optimum of the default search (t_f {best.t_f:.4f})", best.extra["w0"]
    if strategy(problem) == "relaxed":
        w0, best, _ = relaxed_seed(problem, problem.settings.starts)
        return f"from the relaxed optimum (t_f {best.t_f:.4f})", w0
    return guesses(problem, 1)[0]


def _ocp_qp_options(solver, qpsol):
    if solver != "sqpmethod":
        return None
    return {"qpsol": qpsol}
