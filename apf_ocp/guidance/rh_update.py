"""One receding-horizon update as one CasADi Function (:class:`RHUpdate`), the base of
the hybrid's sound and thesis formulations, and the solver options they share."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np


#: the RH update's own success test: primal violation and |grad L|_inf at the returned point
KKT_PRIMAL_TOL = 1e-5
KKT_DUAL_TOL = 1e-3


def solver_options(hyb) -> dict:
    """The RH NLP's solver options beyond the defaults: IPOPT's wall-time cap,
    sqpmethod's QP solver (``hybrid.qpsol``)."""
    if hyb.solver == "ipopt":
        return {"ipopt": {"max_wall_time": hyb.time_budget_s}}
    if hyb.solver == "sqpmethod":
        qp = {"qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
              "daqp": {"error_on_fail": False}, "osqp": {"error_on_fail": False, "osqp": {"verbose": False}}}
        return {"qpsol": hyb.qpsol, "qpsol_options": qp[hyb.qpsol]}
    # fatrop: a lower starting barrier than its default 0.1 (measured: a fifth fewer iterations, same plans)
    return {"fatrop": {"mu_init": 1e-3}}


def slew_rate(scenario, relaxation=None) -> float | None:
    """The RH plans' bound on the control's change [m/s^3]: ``hybrid.rate_limit`` [1/s] times the
    control set's radius (the motorboat's accel_max; the sailboat's push disk), or None when the
    setting is off (0) or the thrust unbounded."""
    rate = scenario.hybrid.rate_limit
    radius = relaxation.radius if relaxation is not None else getattr(scenario.vehicle, "accel_max", float("inf"))
    if rate <= 0 or not math.isfinite(rate * radius):
        return None
    return rate * radius



def planned_control(scenario, relaxation, nlp, u) -> np.ndarray:
    """A command the plant got from elsewhere (the APF fallback's) as a control the RH NLP can start
    from, its u_{-1}: the sailboat's sail angle and drag as its push; clipped into the control bounds
    and (motorboat) onto the thrust disk, so that the next plan's u_{-1} row is feasible (an
    unsaturated APF commands any thrust)."""
    v = np.asarray(u, float) if relaxation is None else np.asarray(relaxation.from_controls(u[None, :]), float)[0]
    a_max = getattr(scenario.vehicle, "accel_max", math.inf) if relaxation is None else math.inf
    norm = float(np.hypot(v[0], v[1]))
    if math.isfinite(a_max) and norm > a_max:  # along the command, onto the disk
        v = v * (a_max / norm)
    lo, hi = nlp.control_bounds(0)
    return np.clip(v, lo, hi)


class RHUpdate:
    """One receding-horizon update as one CasADi Function, ``self.function``:

    ``(x, w, lam_w, lam_g, warm, t) -> (u, dt, w_opt, lam_w_opt, lam_g_opt, ok, primal_violation, dual_residual)``

    x the measured state at time t [s] (the plan sees the fields at the future
    times of its horizon, t + k h/N); w, lam_w, lam_g the previous plan and its multipliers
    (shifted inside when ``warm`` = 1; when 0 the update starts from its own
    first guess, the APF's rollout, and ignores them); u (nu x applied)
    the controls to apply, each for dt [s]; ``ok`` 1 when the returned point
    passes the KKT check (finite, primal violation <= KKT_PRIMAL_TOL,
    |grad L|_inf <= KKT_DUAL_TOL).  With ``hybrid.scheme = "rti"`` a ninth output ``rti_step`` counts
    the real-time iteration's SQP steps to an accepted plan (-1: a held plan; 0: the full solve ran).  No NumPy runs inside it, so it can be
    code-generated with solvers that support it.
    """

    #: the end game's capture OCP (apf_ocp/guidance/capture.py) and the Function (x_N, p) -> time
    #: left after the horizon [s], for the time-to-go terminal; None otherwise
    capture = None
    time_left = None
    #: the fixed-horizon NLP's real-time iteration (apf_ocp/guidance/rti.py) with ``hybrid.scheme = "rti"``
    rti = None
    #: False when the "warm" branch is a cold solve too (Listing B.8 cold-starts every update):
    #: a failed update is then not retried
    warm_starts = True

    def parameters(self, x, t=0.0):  # pragma: no cover - interface
        raise NotImplementedError

    def first_guess(self, x, t=0.0) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def solver_stats(self, warm: int) -> dict:
        """The NLP solver's stats from the last call of ``function`` with that ``warm``."""
        try:
            return self.branches[int(warm)].stats()
        except RuntimeError:  # not evaluated yet
            return {}

    def _compile(self, applied_u, applied_dt, p, w_in, lam_w_in, lam_g_in, x, t, warm_solve, cold_solve):
        """Wrap cold and warm solves (each (x, w, lam_w, lam_g, t) -> outputs) in one switch Function."""
        kkt = self.nlp.kkt_function()
        branches, rti = [], self.rti is not None
        for name, solve in (("cold", cold_solve), ("warm", warm_solve)):
            sol = solve()
            w, lw, lg = sol["x"], sol["lam_x"], sol["lam_g"]
            if "ok" in sol:  # checked already (the real-time iteration: its own bounds, then the full solve's)
                ok, viol, dual = sol["ok"], sol["viol"], sol["dual"]
            else:
                viol, dual = kkt(w, p, lw, lg)
                finite = ca.logic_and(ca.fabs(ca.sum1(w)) < ca.inf, ca.fabs(dual) < ca.inf)  # NaN compares false
                ok = ca.logic_and(finite, ca.logic_and(viol <= KKT_PRIMAL_TOL, dual <= KKT_DUAL_TOL))
            u, dt = applied_u(w), applied_dt(w)
            outs = [u, dt, w, lw, lg, ok, viol, dual]
            if rti:  # the RTI step's flag: 1 accepted, 0 the full solve ran (and 0 on a cold start)
                outs.append(sol.get("rti_step", ca.MX(0)))
            branches.append(ca.Function(f"rh_{name}", [x, w_in, lam_w_in, lam_g_in, t], outs))
        self.branches = branches  # their stats() hold the last solve's (iterations, status)
        switch = ca.Function.conditional("rh_switch", [branches[0]], branches[1])
        xs, ws = ca.MX.sym("x", self.nx), ca.MX.sym("w", self.nlp.nw)
        lws, lgs, warm = ca.MX.sym("lam_w", self.nlp.nw), ca.MX.sym("lam_g", self.nlp.ng), ca.MX.sym("warm")
        ts = ca.MX.sym("t")
        outs = switch(warm, xs, ws, lws, lgs, ts)
        names = ["u", "dt", "w_opt", "lam_w_opt", "lam_g_opt", "ok", "primal_violation", "dual_residual"]
        names += ["rti_step"] if rti else []
        return ca.Function("rh_update", [xs, ws, lws, lgs, warm, ts], outs,
                           ["x", "w", "lam_w", "lam_g", "warm", "t"], names)
