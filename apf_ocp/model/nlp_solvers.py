"""The NLP solver instances of a transcription and what one solve returns.

:class:`NLPSolvers` is the part of :class:`~apf_ocp.model.transcription.MultipleShooting` that
turns its NLP into nlpsol instances (cold, warm, seeded; built once, on first use), solves it and
checks a returned point (``kkt_function``); :class:`Solution` is one solve's result.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import CtrlC, interruptible

SOLVER_DEFAULTS = {
    # honor_original_bounds: IPOPT relaxes bounds by 1e-8 internally; return values inside them
    "ipopt": {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "mu_strategy": "adaptive",
                                             "honor_original_bounds": "yes"}},
    # fatrop 1.1.8 has no wall-time cap, and max_iter does not bound one iteration: its inertia correction
    # (IpSearchDirImpl::compute_search_dir) retries until the factorisation succeeds, with no bound on the
    # primal regularisation and a constant dual one.  Rows of 1e5 with Jacobian entries of 1e6 kept it there
    # for ever; the time-to-go terminal's rows are scaled into (-1, 1) for that (guidance/terminal.py stop_row)
    "fatrop": {"print_time": False, "structure_detection": "auto", "fatrop": {"print_level": 0}},
    "sqpmethod": {"print_time": False, "print_header": False, "print_iteration": False,
                  "print_status": False, "qpsol": "qrqp",
                  "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
                  "hessian_approximation": "exact", "convexify_strategy": "regularize",
                  "error_on_fail": False},
}

#: IPOPT options of the seeded instance: the start is an optimum of a nearby problem (the relaxed one), no
#: multipliers; a small monotone barrier keeps it (Table 3.1: 5 iterations; the adaptive one can wander off)
IPOPT_SEEDED = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6, "mu_strategy": "monotone"}

#: IPOPT options of the warm-start instance: start at the given point and multipliers
IPOPT_WARM = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9, "warm_start_bound_frac": 1e-9,
              "warm_start_slack_bound_push": 1e-9, "warm_start_slack_bound_frac": 1e-9,
              "warm_start_mult_bound_push": 1e-9, "mu_strategy": "monotone", "mu_init": 1e-6}


@dataclass
class Solution:
    """One NLP solve: states (N+1, nx), controls (N, nu), final time, duals and stats."""
    states: np.ndarray
    controls: np.ndarray
    t_f: float
    w: np.ndarray
    lam_w: np.ndarray
    lam_g: np.ndarray
    success: bool
    return_status: str
    iterations: int
    solve_s: float
    objective: float
    max_violation: float = 0.0
    extra: dict = field(default_factory=dict)


class NLPSolvers:
    """Solver instances over ``self.nlp`` (with ``options``, ``solver_name``, ``warm_ipopt``,
    ``lbw``/``ubw``/``lbg``/``ubg``, ``unpack``, ``build_s`` and ``solver_build_s`` of the
    transcription that mixes it in)."""

    @property
    def solver(self):
        """The NLP solver with its default options (built on first use)."""
        return self.solver_for("cold")

    def warm_solver(self):
        """The solver for warm starts from a point and its multipliers (IPOPT_WARM)."""
        return self.solver_for("warm")

    def solver_for(self, kind: str):
        """The nlpsol instance for ``kind``, built once, on first use (its build time is
        added to ``solver_build_s``): "cold" with the default options; "warm" (IPOPT:
        start at the given point and multipliers); "seeded" (IPOPT: a start that is an
        optimum of a nearby problem, e.g. the relaxed one, without multipliers).  For
        fatrop and sqpmethod all kinds are one instance (they take a start as it is, and
        two fatrop instances cannot share one generated C file)."""
        kind = kind if self.solver_name == "ipopt" else "cold"
        if kind not in self._solvers:
            tic = time.perf_counter()
            opts = copy.deepcopy(self.options)
            if kind != "cold":
                opts["ipopt"].update(IPOPT_WARM if kind == "warm" else IPOPT_SEEDED)
                opts["ipopt"].update(self.warm_ipopt if kind == "warm" else {})  # a caller's own, last
            self._solvers[kind] = interruptible(ca.nlpsol, f"ocp_{kind}" if kind != "cold" else "ocp",
                                                self.solver_name, self.nlp, opts)  # seconds at 1000 nodes
            self.solver_build_s += time.perf_counter() - tic
        return self._solvers[kind]

    def kkt_function(self) -> ca.Function:
        """(w, p, lam_w, lam_g) -> (primal violation, |grad L|_inf): the first-order
        optimality check of a returned point, so a success flag does not depend on
        a solver's own report (generated solvers return 0 whatever happened)."""
        w, p = self.nlp["x"], self.nlp["p"]
        lam_w, lam_g = type(w).sym("lam_w", self.nw), type(w).sym("lam_g", self.ng)
        g = self.nlp["g"]
        grad_L = ca.gradient(self.nlp["f"], w) + ca.mtimes(ca.jacobian(g, w).T, lam_g) + lam_w
        parts = [ca.fmax(ca.DM(self.lbg) - g, g - ca.DM(self.ubg)), ca.fmax(ca.DM(self.lbw) - w, w - ca.DM(self.ubw))]
        viol = ca.fmax(ca.mmax(ca.vertcat(*parts)), 0)
        return ca.Function("kkt", [w, p, lam_w, lam_g], [viol, ca.norm_inf(grad_L)],
                           ["w", "p", "lam_w", "lam_g"], ["primal_violation", "dual_residual"])

    @property
    def total_build_s(self) -> float:
        """The graph's build and every solver instance built so far [s]."""
        return self.build_s + self.solver_build_s

    def solve(self, p, w0, lam_w0=None, lam_g0=None, warm=False, seeded=False) -> Solution:
        """One solve from ``w0`` (and multipliers when ``warm``); ``seeded`` when w0 is an
        optimum of a nearby problem.  The solve time excludes building the solver."""
        solver = self.solver_for("warm" if warm else "seeded" if seeded else "cold")
        args = dict(x0=w0, p=p, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        args.update({k: v for k, v in (("lam_x0", lam_w0), ("lam_g0", lam_g0)) if v is not None})
        tic = time.perf_counter()
        with CtrlC(stop=True):  # Ctrl-C stops the solver, whose return status hides it: raised here
            out = solver(**args)
        solve_s = time.perf_counter() - tic
        return self.solution(out, solver.stats(), solve_s)

    def solution(self, out, stats, solve_s) -> Solution:
        """A :class:`Solution` from a solver call's outputs and stats."""
        w = np.asarray(out["x"]).ravel()
        gval = np.asarray(out["g"]).ravel()
        viol = float(np.max(np.concatenate([self.lbg - gval, gval - self.ubg, [0.0]])))
        viol = max(viol, float(np.max(np.concatenate([self.lbw - w, w - self.ubw, [0.0]]))))
        states, controls, t_f = self.unpack(w)
        return Solution(states, controls, t_f, w, np.asarray(out["lam_x"]).ravel(),
                        np.asarray(out["lam_g"]).ravel(), bool(stats.get("success", False)),
                        solver_status(stats), int(stats.get("iter_count", 0)), solve_s, float(out["f"]), viol)


def solver_status(stats: dict) -> str:
    """A solver's return status as text (fatrop reports a number)."""
    status = stats.get("return_status", "")
    if not isinstance(status, str):
        status = str(stats.get("unified_return_status", status))
    return status


def merged_solver_options(solver, user, max_iter, tol):
    """The nlpsol options of ``solver``: SOLVER_DEFAULTS with ``max_iter`` and ``tol``, then the
    ``user``'s (nested dicts merged one level deep)."""
    opts = copy.deepcopy(SOLVER_DEFAULTS[solver])
    if solver == "ipopt":
        opts["ipopt"].update({"max_iter": max_iter, "tol": tol, "constr_viol_tol": tol})
    elif solver == "fatrop":
        # fatrop stalls short of 1e-8 on these problems at a feasible optimum: ask 1e-6 at most
        opts["fatrop"].update({"max_iter": max_iter, "tol": max(tol, 1e-6)})
    else:
        # SQP needs a good start (the relaxed seed gives one): cap its iterations
        opts.update({"max_iter": min(max_iter, 100), "tol_pr": tol, "tol_du": tol})
    for key, value in (user or {}).items():
        if isinstance(value, dict) and isinstance(opts.get(key), dict) and key != "qpsol_options":
            opts[key].update(value)
        else:
            opts[key] = value
    return opts
