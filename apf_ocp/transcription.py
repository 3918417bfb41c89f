"""Direct multiple shooting: the one place that turns a discrete model into an NLP.

The free final time T is carried as an extra state (T_{k+1} = T_k), so every
stage has the same shape and the NLP keeps its stage structure (fatrop detects
it; IPOPT's sparse factorisation likes it).  Decision variables are ordered
stage-wise, [z_0, u_0, z_1, u_1, ..., z_N] with z_k = [x_k; T_k], and so are the
constraints.  The NLP is built once; the start, the goal (or any other
parameters) and the initial guess are inputs of every solve, so repeated solves
pay no build cost.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

SOLVER_DEFAULTS = {
    # honor_original_bounds: IPOPT relaxes bounds by 1e-8 internally; return values inside them
    "ipopt": {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "mu_strategy": "adaptive",
                                             "honor_original_bounds": "yes"}},
    "fatrop": {"print_time": False, "structure_detection": "auto", "fatrop": {"print_level": 0}},
    "sqpmethod": {"print_time": False, "print_header": False, "print_iteration": False,
                  "print_status": False, "qpsol": "qrqp",
                  "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
                  "hessian_approximation": "exact", "convexify_strategy": "regularize",
                  "error_on_fail": False},
}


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


class MultipleShooting:
    """A minimum-time (or time + terminal cost) OCP over ``nodes`` intervals.

    ``step(x, u, dt) -> x_next`` is the discrete model (a CasADi Function);
    ``lbu``/``ubu`` box the controls, ``lbx``/``ubx`` the states (banks),
    ``path(u)`` returns extra stage inequalities g(u) <= 0 (a thrust norm).
    With ``free_time`` the final time is a variable in [t_min, t_max]; the cost
    is T + ``terminal_cost(x_N, p)`` (+ the sum of ``stage_cost(x_k, p) T/N`` over
    the nodes k = 1..N, when given).  ``terminal`` = "fixed" pins x_N to the goal
    parameter, except the state indices in ``free_terminal``.  Parameters
    p = [x_start, x_goal, extra...].
    """

    def __init__(self, step: ca.Function, nx: int, nu: int, nodes: int, *, lbu, ubu, lbx=None, ubx=None,
                 path=None, t_min=1e-3, t_max=200.0, terminal="fixed", terminal_cost=None, n_extra_p=0,
                 solver="ipopt", solver_options=None, max_iter=1000, tol=1e-8, fixed_time=None,
                 free_terminal=(), stage_cost=None):
        tic = time.perf_counter()
        self.nx, self.nu, self.N = nx, nu, nodes
        self.solver_name = solver
        self.nz = nx + 1
        N = nodes
        Z = [ca.SX.sym(f"z{k}", self.nz) for k in range(N + 1)]
        U = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
        p = ca.SX.sym("p", 2 * nx + n_extra_p)
        x_start, x_goal = p[:nx], p[nx:2 * nx]
        self.np = p.numel()
        lbx = [-math.inf] * nx if lbx is None else list(lbx)
        ubx = [math.inf] * nx if ubx is None else list(ubx)
        if fixed_time is not None:
            t_min = t_max = float(fixed_time)
        w, lbw, ubw, g, lbg, ubg = [], [], [], [], [], []
        self._z_index, self._u_index = [], []
        # stage-wise: z_k, u_k; constraints of stage k: (initial), path, gap
        path_fn = None
        if path is not None:
            u_sym = ca.SX.sym("u", nu)
            gp = path(u_sym)
            if gp:
                path_fn = ca.Function("path", [u_sym], [ca.vertcat(*gp)])
        stepN = ca.Function("stage", [Z[0], U[0]],
                            [ca.vertcat(step(Z[0][:nx], U[0], Z[0][nx] / N), Z[0][nx])])
        for k in range(N + 1):
            self._z_index.append(range(len(lbw), len(lbw) + self.nz))
            w.append(Z[k])
            lbw += lbx + [t_min]
            ubw += ubx + [t_max]
            if k == 0:
                g.append(Z[0][:nx] - x_start)
                lbg += [0.0] * nx
                ubg += [0.0] * nx
            if k == N:
                break
            self._u_index.append(range(len(lbw), len(lbw) + nu))
            w.append(U[k])
            lbw += list(lbu)
            ubw += list(ubu)
            g.append(Z[k + 1] - stepN(Z[k], U[k]))  # fatrop wants x_{k+1} - F(x_k, u_k)
            lbg += [0.0] * self.nz
            ubg += [0.0] * self.nz
            if path_fn is not None:
                gk = path_fn(U[k])
                g.append(gk)
                lbg += [-math.inf] * gk.numel()
                ubg += [0.0] * gk.numel()
        xN = Z[N][:nx]
        if terminal not in ("fixed", "free"):
            raise ValueError(f"terminal must be 'fixed' or 'free', not {terminal!r}")
        if terminal == "fixed":
            pinned = [i for i in range(nx) if i not in set(free_terminal)]
            g.append(ca.vertcat(*[xN[i] - x_goal[i] for i in pinned]))
            lbg += [0.0] * len(pinned)
            ubg += [0.0] * len(pinned)
        cost = Z[0][nx] if fixed_time is None else 0
        if terminal_cost is not None:
            cost = cost + terminal_cost(xN, p)
        if stage_cost is not None:  # sum over the nodes after the first, times the interval length
            for k in range(1, N + 1):
                cost = cost + stage_cost(Z[k][:nx], p) * Z[k][nx] / N
        self.lbw, self.ubw = np.array(lbw, float), np.array(ubw, float)
        self.lbg, self.ubg = np.array(lbg, float), np.array(ubg, float)
        nlp = {"x": ca.vertcat(*w), "p": p, "f": cost, "g": ca.vertcat(*g)}
        opts = _solver_options(solver, solver_options, max_iter, tol)
        if solver == "fatrop":
            opts["equality"] = [bool(lo == hi) for lo, hi in zip(lbg, ubg)]
        self._nlp, self._opts = nlp, opts
        self.solver = ca.nlpsol("ocp", solver, nlp, opts)
        self._warm_solver = None
        self.build_s = time.perf_counter() - tic

    # -- packing
    def pack(self, states, controls, t_f) -> np.ndarray:
        w = np.zeros(len(self.lbw))
        for k, idx in enumerate(self._z_index):
            w[idx.start:idx.stop - 1] = states[k]
            w[idx.stop - 1] = t_f
        for k, idx in enumerate(self._u_index):
            w[idx.start:idx.stop] = controls[k]
        return w

    def unpack(self, w):
        w = np.asarray(w).ravel()
        states = np.array([w[idx.start:idx.stop - 1] for idx in self._z_index])
        controls = np.array([w[idx.start:idx.stop] for idx in self._u_index])
        return states, controls, float(w[self._z_index[0].stop - 1])

    def warm_solver(self):
        """An IPOPT instance set up for warm starts (built once, on first use)."""
        if self._warm_solver is None:
            opts = dict(self._opts)
            if self.solver_name == "ipopt":
                ip = dict(opts.get("ipopt", {}))
                ip.update({"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
                           "warm_start_bound_frac": 1e-9, "warm_start_slack_bound_push": 1e-9,
                           "warm_start_slack_bound_frac": 1e-9, "warm_start_mult_bound_push": 1e-9,
                           "mu_strategy": "monotone", "mu_init": 1e-6})
                opts["ipopt"] = ip
            self._warm_solver = ca.nlpsol("ocp_warm", self.solver_name, self._nlp, opts)
        return self._warm_solver

    def solve(self, p, w0, lam_w0=None, lam_g0=None, warm=False) -> Solution:
        solver = self.warm_solver() if warm else self.solver
        args = dict(x0=w0, p=p, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        if lam_w0 is not None:
            args["lam_x0"] = lam_w0
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        tic = time.perf_counter()
        out = solver(**args)
        solve_s = time.perf_counter() - tic
        stats = solver.stats()
        w = np.asarray(out["x"]).ravel()
        gval = np.asarray(out["g"]).ravel()
        viol = float(np.max(np.concatenate([self.lbg - gval, gval - self.ubg, [0.0]])))
        viol = max(viol, float(np.max(np.concatenate([self.lbw - w, w - self.ubw, [0.0]]))))
        states, controls, t_f = self.unpack(w)
        status = stats.get("return_status", "")
        if not isinstance(status, str):  # fatrop reports a number
            status = str(stats.get("unified_return_status", status))
        return Solution(states, controls, t_f, w, np.asarray(out["lam_x"]).ravel(),
                        np.asarray(out["lam_g"]).ravel(), bool(stats.get("success", False)), status,
                        int(stats.get("iter_count", 0)), solve_s, float(out["f"]), viol)


def _solver_options(solver, user, max_iter, tol):
    import copy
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
        if isinstance(value, dict) and isinstance(opts.get(key), dict):
            opts[key].update(value)
        else:
            opts[key] = value
    return opts
