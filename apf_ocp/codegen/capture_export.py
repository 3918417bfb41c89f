"""The time-to-go hybrid's extra Functions for C (``hybrid.terminal = "time_to_go"``):

- ``time_left(w, x, t) -> left``: the time the vehicle still needs after plan w's horizon [s]
  (the RH NLP's terminal cost at w's x_N, with p = [x, goal, t] as the update forms it), which the
  C runtime keeps after each plan to decide when the end game starts (HybridGuidance._capture);
- ``capture_update(x, t, w_last, has_last, w_plan, left, previous) -> (u, dt, applied, w, ok, viol, dual)``:
  one full solve of the capture OCP (guidance/capture.py), seeded as :meth:`Capture.guess` does
  (the last capture plan from the measured state, its final time less one hybrid step, when
  ``has_last`` = 1; else the fixed-horizon plan ``w_plan`` stretched to its horizon plus ``left``),
  checked as :meth:`Capture._accepted` does (finite, KKT_PRIMAL_TOL, KKT_DUAL_TOL) and with its
  ``applied`` first intervals (all N within the last hybrid step), each for ``dt`` = T/N; ``u`` is
  nu x N in the vehicle's controls; ``previous`` the control applied last, in the NLP's control space
  (the rate limit's u_{-1}, ``hybrid.rate_limit``; unused without it);
- ``applied_control(u) -> u_nlp``: the vehicle's control in the NLP's control space (the sailboat's
  push and drag, ``Relaxation.effect_map``), what the runtime keeps as that ``previous``.

Python solves the capture OCP with IPOPT (its solver is fixed there); the export builds the same
NLP (``capture.nlp.nlp``: the same variables, bounds and constraints) with fatrop, which generates
C.  Python takes one RTI step per capture update after the first with ``hybrid.scheme = "rti"``;
this export solves in full every time (the capture's RTI in C is not done yet).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..guidance.capture import Capture
from ..guidance.rh_update import KKT_DUAL_TOL, KKT_PRIMAL_TOL
from ..model.nlp_solvers import merged_solver_options


def aimed_goal(scenario, rh) -> ca.DM:
    """The capture's goal entries of p (:meth:`Capture.aim` of the RH's p): constants of the scenario."""
    nx = rh.nlp.nx
    return ca.DM(Capture.aim(scenario, rh.parameters(np.zeros(nx), 0.0))[nx:2 * nx])


def rh_goal(rh) -> ca.DM:
    """The fixed-horizon NLP's goal entries of p (:meth:`SoundRH.parameters`)."""
    nx = rh.nlp.nx
    return ca.DM(rh.parameters(np.zeros(nx), 0.0)[nx:2 * nx])


def time_left_function(rh) -> ca.Function:
    """(the terminal cost reads x_N, the goal and t of p, not its u_prev, which is left 0)"""
    nlp = rh.nlp
    w, x, t = ca.MX.sym("w", nlp.nw), ca.MX.sym("x", nlp.nx), ca.MX.sym("t")
    left = rh.time_left(w[nlp.x_slice(nlp.N)], nlp.parameter_vector(x, rh_goal(rh), t))
    return ca.Function("time_left", [w, x, t], [left], ["w", "x", "t"], ["left"])


def applied_control_function(rh) -> ca.Function:
    """u_prev from an applied control, as :func:`apf_ocp.guidance.rh_update.planned_control` forms it:
    the sailboat's push; the motorboat's command scaled along itself onto the thrust disk; clipped into
    the bounds (an unsaturated APF command would make the next plan's u_prev row infeasible)."""
    u = ca.MX.sym("u", len(rh.scenario.vehicle.controls))
    mapped = u if rh.relaxation is None else rh.relaxation.effect_map(u)
    a_max = getattr(rh.scenario.vehicle, "accel_max", math.inf) if rh.relaxation is None else math.inf
    if math.isfinite(a_max):
        mapped = mapped * ca.fmin(1.0, a_max / ca.sqrt(ca.sumsqr(mapped[:2]) + 1e-300))
    lo, hi = rh.nlp.control_bounds(0)
    mapped = ca.fmin(ca.fmax(mapped, ca.DM(lo)), ca.DM(hi))
    return ca.Function("applied_control", [u], [mapped], ["u"], ["u_nlp"])


def final_time_index(nlp) -> int:
    """Where T (the free final time, the last entry of z_0) lies in w."""
    return nlp.u_slice(0).start - 1


def capture_guess(capture, hyb, rh_nlp, x, w_last, has_last, w_plan, left, previous):
    """:meth:`Capture.guess` in CasADi (both branches, chosen by ``has_last``)."""
    nlp, N = capture.nlp, capture.nlp.N

    def columns(w, source):
        states = ca.horzcat(x, *[w[source.x_slice(k)] for k in range(1, N + 1)])
        return states, ca.horzcat(*[w[source.u_slice(k)] for k in range(N)])
    states, controls = columns(w_last, nlp)
    from_last = nlp.pack(states, controls, ca.fmax(w_last[final_time_index(nlp)] - hyb.step, hyb.dt), previous)
    states, controls = columns(w_plan, rh_nlp)
    stretched = nlp.pack(states, controls, ca.fmin(hyb.horizon + ca.fmax(left, 0.0), capture.t_max),
                         previous)
    return ca.if_else(has_last, from_last, stretched)


def capture_solver(capture, hyb) -> ca.Function:
    """The capture NLP (capture.nlp.nlp) with fatrop, the RH NLP's options."""
    nlp = capture.nlp
    opts = merged_solver_options("fatrop", {"fatrop": {"mu_init": 1e-3}}, hyb.max_iter, 1e-6)
    opts["equality"] = [bool(lo == hi) for lo, hi in zip(nlp.lbg, nlp.ubg)]
    return ca.nlpsol("capture_solver", "fatrop", nlp.nlp, opts)


def capture_update_function(scenario, rh) -> ca.Function:
    capture, hyb = rh.capture, scenario.hybrid
    nlp, N, nx = capture.nlp, capture.nlp.N, rh.nlp.nx
    x, t, left, has_last = ca.MX.sym("x", nx), ca.MX.sym("t"), ca.MX.sym("left"), ca.MX.sym("has_last")
    w_last, w_plan = ca.MX.sym("w_last", nlp.nw), ca.MX.sym("w_plan", rh.nlp.nw)
    previous = ca.MX.sym("previous", nlp.n_prev)
    prev = previous if nlp.n_prev else None
    p = nlp.parameter_vector(x, aimed_goal(scenario, rh), t, prev)
    w0 = capture_guess(capture, hyb, rh.nlp, x, w_last, has_last, w_plan, left, prev)
    sol = capture_solver(capture, hyb)(x0=w0, p=p, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
    w = sol["x"]
    viol, dual = capture.kkt(w, p, sol["lam_x"], sol["lam_g"])
    finite = ca.logic_and(ca.fabs(ca.sum1(w)) < ca.inf, ca.fabs(dual) < ca.inf)  # NaN compares false
    ok = ca.logic_and(finite, ca.logic_and(viol <= KKT_PRIMAL_TOL, dual <= KKT_DUAL_TOL))
    T = w[final_time_index(nlp)]
    dt = T / N
    cols = [w[nlp.u_slice(k)] for k in range(N)]
    if capture.relaxation is not None:
        cols = [capture.relaxation.control_map(c) for c in cols]
    applied = ca.if_else(T <= hyb.step + 1e-9, N, ca.fmin(ca.fmax(1, ca.ceil(hyb.step / dt - 1e-9)), N))
    return ca.Function("capture_update", [x, t, w_last, has_last, w_plan, left, previous],
                       [ca.horzcat(*cols), dt, applied, w, ok, viol, dual],
                       ["x", "t", "w_last", "has_last", "w_plan", "left", "previous"],
                       ["u", "dt", "applied", "w", "ok", "primal_violation", "dual_residual"])
