"""The baseline APF law rolled out as a guess: closed loop on the planner's model, resampled
onto an OCP's grid (:func:`apf_guess`, a seed of the minimum-time search), and open loop as
one CasADi Function over an RH NLP's horizon (:func:`apf_plan_guess`, the hybrid's cold start).

Both read only the NLP's stage API (``pack``, ``control_bounds``) and the problem's
``model``, ``planner``, ``nodes``, ``relaxation``, ``scenario`` and ``settings``, so the
OCP package calls them without guidance importing it.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..sim.simulate import goal_state, simulate
from .apf import APFGuidance, initial_memory


def apf_guess(problem) -> np.ndarray:
    """The baseline APF's closed-loop rollout (the law on the true model, run in the
    planner's), resampled onto the OCP grid: positions and velocities at the
    nodes, controls held, clipped into the bounds."""
    law = APFGuidance(problem.model)
    roll = simulate(problem.planner, law)
    if roll.ended == "interrupted":  # Ctrl-C: no guess, no result
        raise KeyboardInterrupt
    N = problem.nodes
    T = float(roll.t[-1])
    tn = np.linspace(0.0, T, N + 1)
    states = np.array([np.interp(tn, roll.t, roll.states[:, i]) for i in range(roll.states.shape[1])]).T
    states[-1] = goal_state(problem.scenario)
    mid = 0.5 * (tn[:-1] + tn[1:])
    idx = np.minimum(np.searchsorted(roll.t, mid) - 1, len(roll.controls) - 1).clip(0)
    lbu, ubu = problem.nlp.control_bounds(0)
    controls = roll.controls[idx]
    if problem.relaxation is not None:  # the APF's sail angles as pushes of the convexified set
        u = ca.SX.sym("u", controls.shape[1])
        effect = ca.Function("effect_map", [u], [problem.relaxation.effect_map(u)])
        controls = np.array([np.asarray(effect(c)).ravel() for c in controls])
    controls = np.clip(controls, lbu, ubu)
    return problem.nlp.pack(states, controls, min(T, problem.settings.t_f_max))


def apf_plan_guess(law_function: ca.Function, planner, nlp, dt: float, relaxation=None) -> ca.Function:
    """``(x, t, u_prev) -> w``: the APF law (``law_function``, see
    :func:`apf_ocp.guidance.apf.apf_law_function`) rolled out open loop from x at
    time t [s] over ``nlp``'s horizon in the planner's model (intervals of ``dt``),
    as a guess for an RH NLP: controls clipped into the bounds, or mapped to the
    relaxed control set; ``u_prev`` the control before the plan (``nlp.n_prev`` values: none
    without a rate limit).  One Function, so the RH update can form its own cold start."""
    nx = planner.nx
    x, mem, t = ca.SX.sym("x", nx), ca.SX.sym("memory", len(initial_memory())), ca.SX.sym("t")
    u, mem_next, _, _ = law_function(x, mem, t)
    step = ca.Function("apf_guess_step", [ca.vertcat(x, mem, t)],
                       [ca.vertcat(planner.planner_step(x, u, dt, t), mem_next, t + dt), u])
    x0, t0 = ca.MX.sym("x", nx), ca.MX.sym("t")
    roll, us = step.mapaccum(nlp.N)(ca.vertcat(x0, ca.DM(initial_memory()), t0))
    states = ca.horzcat(x0, roll[:nx, :])
    if relaxation is not None:  # the APF's sail angles as pushes
        uu = ca.SX.sym("u", us.size1())
        us = ca.Function("effect_map", [uu], [relaxation.effect_map(uu)]).map(nlp.N)(us)
    else:
        lo, hi = nlp.control_bounds(0)
        us = ca.fmin(ca.fmax(us, ca.DM(lo)), ca.DM(hi))
    previous = ca.MX.sym("u_prev", nlp.n_prev)
    w = nlp.pack(states, us, previous=previous if nlp.n_prev else None)
    return ca.Function("apf_plan_guess", [x0, t0, previous], [w], ["x", "t", "u_prev"], ["w"])
