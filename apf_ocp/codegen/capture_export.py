"""The time-to-go hybrid's extra Functions for C (``hybrid.terminal = "time_to_go"``):

- ``time_left(w, x, t) -> left``: the time the vehicle still needs after plan w's horizon [s]
  (the RH NLP's terminal cost at w's x_N, with p = [x, goal, t] as the update forms it), which the
  C runtime keeps after each plan to decide when the end game starts (HybridGuidance._capture);
- ``capture_update(x, t, w_last, has_last, w_plan, left, previous) -> (u, dt, applied, w, lam_w, lam_g, ok,
  viol, dual)``: one full solve of the capture OCP (guidance/capture.py), seeded by
  :func:`~apf_ocp.guidance.capture.capture_guess` (the Python law's own guess: the last capture plan
  from the measured state when ``has_last`` = 1, else the fixed-horizon plan ``w_plan`` stretched to
  its horizon plus ``left``), checked as :meth:`Capture._accepted` does (finite, KKT_PRIMAL_TOL,
  KKT_DUAL_TOL) and with its ``applied`` first intervals (all N within the last hybrid step), each for
  ``dt`` = T/N; ``u`` is nu x N in the vehicle's controls; ``previous`` the control applied last, in
  the NLP's control space (the rate limit's u_{-1}, ``hybrid.rate_limit``; unused without it);
- with ``hybrid.scheme = "rti"`` the capture's real-time iteration, as :meth:`Capture.prepare` and
  :meth:`Capture.rti_step`: ``capture_prepare(w, lam_w, lam_g, applied, t_next)`` re-times the last
  capture plan (:func:`~apf_ocp.guidance.capture.retimed_plan`, the same function the Python law calls)
  and forms its QP, and ``capture_feedback(x, t, w_bar, lam_w_bar, lam_g_bar, qp_matrices, qp_vectors,
  previous)`` takes its SQP steps at the measured state (``Capture.steps``, at most RTI_MAX_STEPS) until
  one passes the RTI's bounds;
- ``rh_guess(x, t, u_prev) -> w``: the APF's rollout (``SoundRH.guess``), the plan a capture rescue
  stretches after a cold failure;
- ``applied_control(u) -> u_nlp``: an APF command in the NLP's control space (the sailboat's
  push and drag, ``Relaxation.effect_map``; the motorboat's onto its thrust disk), what the runtime
  keeps as that ``previous`` after an APF step (a plan step keeps the plan's own control).

Python solves the capture OCP with IPOPT (its solver is fixed there); the export builds the same
NLP (``capture.nlp.nlp``: the same variables, bounds and constraints) with fatrop, which generates
C, so the full solves' points (and the multipliers the next RTI step starts from) differ in the
last digits.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..guidance.capture import Capture, capture_guess, final_time_index, retimed_plan
from ..guidance.rh_update import KKT_DUAL_TOL, KKT_PRIMAL_TOL
from ..guidance.rti import checked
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


def capture_solver(capture, hyb) -> ca.Function:
    """The capture NLP (capture.nlp.nlp) with fatrop, the RH NLP's options."""
    nlp = capture.nlp
    opts = merged_solver_options("fatrop", {"fatrop": {"mu_init": 1e-3}}, hyb.max_iter, 1e-6)
    opts["equality"] = [bool(lo == hi) for lo, hi in zip(nlp.lbg, nlp.ubg)]
    return ca.nlpsol("capture_solver", "fatrop", nlp.nlp, opts)


def capture_controls(capture, hyb, w):
    """(u nu x N in the vehicle's controls, dt = T/N, applied): as :meth:`Capture._accepted` applies them."""
    nlp, N = capture.nlp, capture.nlp.N
    T = w[final_time_index(nlp)]
    dt = T / N
    cols = [w[nlp.u_slice(k)] for k in range(N)]
    if capture.relaxation is not None:
        cols = [capture.relaxation.control_map(c) for c in cols]
    applied = ca.if_else(T <= hyb.step + 1e-9, N, ca.fmin(ca.fmax(1, ca.ceil(hyb.step / dt - 1e-9)), N))
    return ca.horzcat(*cols), dt, applied


def capture_update_function(scenario, rh) -> ca.Function:
    capture, hyb = rh.capture, scenario.hybrid
    nlp, nx = capture.nlp, rh.nlp.nx
    x, t, left, has_last = ca.MX.sym("x", nx), ca.MX.sym("t"), ca.MX.sym("left"), ca.MX.sym("has_last")
    w_last, w_plan = ca.MX.sym("w_last", nlp.nw), ca.MX.sym("w_plan", rh.nlp.nw)
    previous = ca.MX.sym("previous", nlp.n_prev)
    prev = previous if nlp.n_prev else None
    p = nlp.parameter_vector(x, aimed_goal(scenario, rh), t, prev)
    w0 = capture_guess(capture, rh.nlp, x, w_last, has_last, w_plan, left, prev)
    sol = capture_solver(capture, hyb)(x0=w0, p=p, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
    w = sol["x"]
    viol, dual = capture.kkt(w, p, sol["lam_x"], sol["lam_g"])
    ok = checked(w, viol, dual, KKT_PRIMAL_TOL, KKT_DUAL_TOL)
    u, dt, applied = capture_controls(capture, hyb, w)
    return ca.Function("capture_update", [x, t, w_last, has_last, w_plan, left, previous],
                       [u, dt, applied, w, sol["lam_x"], sol["lam_g"], ok, viol, dual],
                       ["x", "t", "w_last", "has_last", "w_plan", "left", "previous"],
                       ["u", "dt", "applied", "w", "lam_w", "lam_g", "ok", "primal_violation", "dual_residual"])


def capture_prepare_function(rh) -> ca.Function:
    """``capture_prepare(w, lam_w, lam_g, applied, t_next) -> (w_bar, lam_w_bar, lam_g_bar, qp_matrices,
    qp_vectors)``: :meth:`Capture.prepare`, the last capture plan re-timed (:func:`retimed_plan`) and the
    RTI's QP there, for the update at ``t_next`` [s] (1 <= applied < N: with all N applied there is none)."""
    capture, hyb = rh.capture, rh.scenario.hybrid
    nlp, rti = capture.nlp, capture.rti
    w, lam_w, lam_g = ca.MX.sym("w", nlp.nw), ca.MX.sym("lam_w", nlp.nw), ca.MX.sym("lam_g", nlp.ng)
    applied, t_next = ca.MX.sym("applied"), ca.MX.sym("t_next")
    wb, lwb, lgb = retimed_plan(nlp, rti.stage_rows, w, lam_w, lam_g, applied, hyb.dt)
    return ca.Function("capture_prepare", [w, lam_w, lam_g, applied, t_next], [wb, lwb, lgb, *rti.prepare(wb, lgb, t_next)],
                       ["w", "lam_w", "lam_g", "applied", "t_next"],
                       ["w_bar", "lam_w_bar", "lam_g_bar", "qp_matrices", "qp_vectors"])


def capture_feedback_function(scenario, rh) -> ca.Function:
    """``capture_feedback(x, t, w_bar, lam_w_bar, lam_g_bar, qp_matrices, qp_vectors, previous) -> (u, dt,
    applied, w, lam_w, lam_g, ok, viol, dual)``: :meth:`Capture.rti_step`, the RTI's SQP steps at the
    measured state until one passes RTI_PRIMAL_TOL / RTI_DUAL_TOL (``ok`` 0: the runtime solves in full)."""
    capture, hyb = rh.capture, scenario.hybrid
    nlp, rti, nx = capture.nlp, capture.rti, rh.nlp.nx
    x, t = ca.MX.sym("x", nx), ca.MX.sym("t")
    wb, lwb, lgb = ca.MX.sym("w_bar", nlp.nw), ca.MX.sym("lam_w_bar", nlp.nw), ca.MX.sym("lam_g_bar", nlp.ng)
    data = [ca.MX.sym(rti.prepare.name_out(i), rti.prepare.sparsity_out(i)) for i in range(rti.prepare.n_out())]
    previous = ca.MX.sym("previous", nlp.n_prev)
    p = nlp.parameter_vector(x, aimed_goal(scenario, rh), t, previous if nlp.n_prev else None)
    w, lam_w, lam_g, ok, viol, dual, _ = capture.steps(x, p, wb, lwb, lgb, *data)
    u, dt, applied = capture_controls(capture, hyb, w)
    return ca.Function("capture_feedback", [x, t, wb, lwb, lgb, *data, previous],
                       [u, dt, applied, w, lam_w, lam_g, ok, viol, dual],
                       ["x", "t", "w_bar", "lam_w_bar", "lam_g_bar", *rti.prepare.name_out(), "previous"],
                       ["u", "dt", "applied", "w", "lam_w", "lam_g", "ok", "primal_violation", "dual_residual"])
