"""Direct multiple shooting: the one place that turns a discrete model into an NLP.

With a free final time T, T is carried as an extra state (T_{k+1} = T_k), so every
stage has the same shape and the NLP keeps its stage structure (fatrop detects
it; IPOPT's sparse factorisation likes it).  With a fixed horizon T is a constant,
not a variable: the T_k rows would be linearly dependent (sqpmethod's QP then
fails with "Search direction becomes too small").  Decision variables are ordered
stage-wise, [z_0, u_0, z_1, u_1, ..., z_N] with z_k = x_k (fixed T) or [x_k; T_k],
and so are the constraints.  The NLP is built once; the parameters and the guess
are inputs of every solve, so repeated solves pay no build cost.

Stage API (as acados's per-stage get/set): ``x_slice(k)``, ``u_slice(k)``, ``control_bounds(k)`` /
``set_control_bounds(k, lo, hi)``, ``shift`` of the primal and both duals for a warm start.  The
solver instances and a solve's :class:`~apf_ocp.model.nlp_solvers.Solution` are in
:mod:`apf_ocp.model.nlp_solvers`.
"""
from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from .nlp_solvers import NLPSolvers, merged_solver_options

class MultipleShooting(NLPSolvers):
    """A minimum-time (or time + terminal cost) OCP over ``nodes`` intervals.

    ``step(x, u, dt, t) -> x_next`` is the discrete model (a CasADi Function) from
    absolute time t [s]: node k is at t0 + k T/N, t0 the last parameter;
    ``lbu``/``ubu`` box the controls, ``lbx``/``ubx`` the states (banks),
    ``path(u)`` returns extra stage inequalities g(u) <= 0 (a thrust norm), and
    ``state_path(x_k, u_k, dt, t_k)`` inequalities of a stage's state, control,
    interval length and time (islands at the node and along the interval).
    The final time is a variable in [t_min, t_max], or the constant
    ``fixed_time`` [s].  The cost is T (free time only) + ``terminal_cost(x_N, p)``
    (+ the sum of ``stage_cost(x_k, p) T/N`` over the nodes k = 1..N, when given).
    ``terminal`` = "fixed" pins x_N to the goal parameter, except the state
    indices in ``free_terminal``, of ``terminal_map(x_N, t_N)`` when given (a ground velocity);
    ``terminal_path(x_N, p)`` adds g <= 0.  p = [x_start, x_goal, extra..., t0], t0 [s] the first node's time.

    ``rate_limit`` [control units / s] bounds the control's change: |u_k - u_{k-1}| <= rate_limit T/N
    (an actuator's slew rate; a jerk bound when u is an acceleration).  Each stage then carries the
    control before it, z_k = [x_k; u_{k-1}] (+ T_k), so the bound is a row of stage k alone and the
    stage structure holds; u_{-1}, the control applied before the plan, is a parameter:
    p = [x_start, x_goal, extra..., u_prev, t0] (:meth:`parameter_vector`).
    """

    def __init__(self, step: ca.Function, nx: int, nu: int, nodes: int, *, lbu, ubu, lbx=None, ubx=None,
                 path=None, t_min=1e-3, t_max=200.0, terminal="fixed", terminal_cost=None, n_extra_p=0,
                 solver="ipopt", solver_options=None, max_iter=1000, tol=1e-8, fixed_time=None,
                 free_terminal=(), stage_cost=None, state_path=None, symbolic="SX", terminal_path=None,
                 terminal_map=None, rate_limit=None):
        if terminal not in ("fixed", "free"):
            raise ValueError(f"terminal must be 'fixed' or 'free', not {terminal!r}")
        tic = time.perf_counter()
        self.nx, self.nu, self.N = nx, nu, nodes
        self.solver_name = solver
        self.fixed_time = None if fixed_time is None else float(fixed_time)
        self.rate_limit = None if rate_limit is None or not math.isfinite(rate_limit) else float(rate_limit)
        self.n_prev = nu if self.rate_limit is not None else 0  # u_{k-1} carried in z_k
        self._t = nx + self.n_prev  # where T_k lies in z_k (free final time)
        self.nz = nx + self.n_prev + (0 if self.fixed_time is not None else 1)
        nxp = nx + self.n_prev
        N = nodes
        # SX inlines every stage (fastest in Python); MX calls one stage Function per
        # interval, so generated C stays small (one copy of the dynamics)
        sym = {"SX": ca.SX, "MX": ca.MX}[symbolic].sym
        Z = [sym(f"z{k}", self.nz) for k in range(N + 1)]
        U = [sym(f"u{k}", nu) for k in range(N)]
        p = sym("p", 2 * nx + n_extra_p + self.n_prev + 1)
        x_start, x_goal, t0 = p[:nx], p[nx:2 * nx], p[-1]
        u_prev = p[p.numel() - 1 - self.n_prev:p.numel() - 1]
        self.np = p.numel()
        lbx = [-math.inf] * nx if lbx is None else list(lbx)
        ubx = [math.inf] * nx if ubx is None else list(ubx)
        if self.n_prev:  # the carried control has the control's bounds
            lbx, ubx = lbx + list(lbu), ubx + list(ubu)
        z_lo, z_hi = (lbx, ubx) if self.fixed_time is not None else (lbx + [t_min], ubx + [t_max])
        path_fn = None
        if path is not None:
            u_sym = ca.SX.sym("u", nu)
            gp = path(u_sym)
            if gp:
                path_fn = ca.Function("path", [u_sym], [ca.vertcat(*gp)])
        z_sym, u_sym, t_sym = ca.SX.sym("z", self.nz), ca.SX.sym("u", nu), ca.SX.sym("t")
        dt_sym = z_sym[self._t] / N if self.fixed_time is None else self.fixed_time / N
        stage = step(z_sym[:nx], u_sym, dt_sym, t_sym)
        if self.n_prev:
            stage = ca.vertcat(stage, u_sym)
        if self.fixed_time is None:
            stage = ca.vertcat(stage, z_sym[self._t])
        stage_fn = ca.Function("stage", [z_sym, u_sym, t_sym], [stage])
        self.stage_fn = stage_fn
        self.warm_ipopt = {}  # IPOPT options of the warm instance beyond IPOPT_WARM (set before its first use)
        state_path_fn = None
        gs = list(state_path(z_sym[:nx], u_sym, dt_sym, t_sym) or []) if state_path is not None else []
        if self.n_prev:  # the slew rate, scaled to O(1): |u_k - u_{k-1}|^2 / (rate dt)^2 - 1 <= 0
            gs.append(ca.sumsqr(u_sym - z_sym[nx:nxp]) / (self.rate_limit * dt_sym) ** 2 - 1)
        if gs:
            state_path_fn = ca.Function("state_path", [z_sym, u_sym, t_sym], [ca.vertcat(*gs)])
        # node k's absolute time t0 + k T/N (T from stage k's own copy, so each stage stays local)
        times = [t0 + k * (Z[k][self._t] if self.fixed_time is None else self.fixed_time) / N for k in range(N)]
        w, lbw, ubw, g, lbg, ubg = [], [], [], [], [], []
        self._z_index, self._u_index, self._g_stage = [], [], []

        def add_g(expr, lo, hi):
            g.append(expr)
            lbg.extend(lo)
            ubg.extend(hi)

        mapped = None
        if symbolic == "MX":  # all stages in one mapped call: its derivatives are loops in C, not N copies
            mapped = ca.horzsplit(stage_fn.map(N)(ca.horzcat(*Z[:N]), ca.horzcat(*U), ca.horzcat(*times)))
        for k in range(N + 1):  # stage-wise: z_k, u_k; then stage k's constraints
            self._z_index.append(range(len(lbw), len(lbw) + self.nz))
            w.append(Z[k])
            lbw += z_lo
            ubw += z_hi
            if k == 0:
                add_g(Z[0][:nxp] - ca.vertcat(x_start, u_prev), [0.0] * nxp, [0.0] * nxp)
                self._g_initial = range(0, nxp)
            if k == N:
                break
            self._u_index.append(range(len(lbw), len(lbw) + nu))
            w.append(U[k])
            lbw += list(lbu)
            ubw += list(ubu)
            first = len(lbg)
            F = stage_fn(Z[k], U[k], times[k]) if mapped is None else mapped[k]
            add_g(Z[k + 1] - F, [0.0] * self.nz, [0.0] * self.nz)  # fatrop: x_{k+1} - F
            if path_fn is not None:
                gk = path_fn(U[k])
                add_g(gk, [-math.inf] * gk.numel(), [0.0] * gk.numel())
            if state_path_fn is not None:
                gk = state_path_fn(Z[k], U[k], times[k])
                add_g(gk, [-math.inf] * gk.numel(), [0.0] * gk.numel())
            self._g_stage.append(range(first, len(lbg)))
        xN = Z[N][:nx]
        if terminal == "fixed":
            pinned = [i for i in range(nx) if i not in set(free_terminal)]
            tN = t0 + (Z[N][self._t] if self.fixed_time is None else self.fixed_time)
            yN = xN if terminal_map is None else terminal_map(xN, tN)
            add_g(ca.vertcat(*[yN[i] - x_goal[i] for i in pinned]), [0.0] * len(pinned), [0.0] * len(pinned))
        if terminal_path is not None:
            gN = terminal_path(xN, p)
            add_g(gN, [-math.inf] * gN.numel(), [0.0] * gN.numel())
        T = Z[0][self._t] if self.fixed_time is None else self.fixed_time
        cost = Z[0][self._t] if self.fixed_time is None else 0
        if terminal_cost is not None:
            cost = cost + terminal_cost(xN, p)
        if stage_cost is not None:  # sum over the nodes after the first, times the interval length
            for k in range(1, N + 1):
                Tk = Z[k][self._t] if self.fixed_time is None else T
                cost = cost + stage_cost(Z[k][:nx], p) * Tk / N
        self.lbw, self.ubw = np.array(lbw, float), np.array(ubw, float)
        self.lbg, self.ubg = np.array(lbg, float), np.array(ubg, float)
        nlp = {"x": ca.vertcat(*w), "p": p, "f": cost, "g": ca.vertcat(*g)}
        opts = merged_solver_options(solver, solver_options, max_iter, tol)
        if solver == "fatrop":
            opts["equality"] = [bool(lo == hi) for lo, hi in zip(lbg, ubg)]
        self.nlp, self.options = nlp, opts
        self._solvers = {}  # kind -> nlpsol, each built on first use (solver_for)
        self.solver_build_s = 0.0
        self.build_s = time.perf_counter() - tic

    # -- the stage API
    @property
    def nw(self) -> int:
        return len(self.lbw)

    @property
    def ng(self) -> int:
        return len(self.lbg)

    def x_slice(self, k: int) -> slice:
        """Where the state x_k (without T) lies in w, k = 0..N."""
        idx = self._z_index[k]
        return slice(idx.start, idx.start + self.nx)

    def u_slice(self, k: int) -> slice:
        """Where the control u_k lies in w, k = 0..N-1."""
        idx = self._u_index[k]
        return slice(idx.start, idx.stop)

    @property
    def initial_rows(self) -> list:
        """The rows of g that pin z_0 to p: x_0 = x_start (and u_{-1} = u_prev)."""
        return list(self._g_initial)

    def previous_slice(self, k: int) -> slice:
        """Where u_{k-1}, the control before stage k, lies in w (empty without ``rate_limit``)."""
        start = self._z_index[k].start + self.nx
        return slice(start, start + self.n_prev)

    def parameter_vector(self, x, goal, t, previous=None, w=None):
        """p = [x, goal, u_prev, t] (NumPy, or CasADi when an argument is symbolic); u_prev is
        ``previous``, else w's u_{-1} (its z_0's carried control), else 0; without ``rate_limit``
        p = [x, goal, t]."""
        parts = [x, goal]
        if self.n_prev:
            if previous is None:
                previous = w[self.previous_slice(0)] if w is not None else np.zeros(self.n_prev)
            parts.append(previous)
        parts.append(t)
        if any(isinstance(v, (ca.SX, ca.MX)) for v in parts):
            return ca.vertcat(*[v if isinstance(v, (ca.SX, ca.MX)) else ca.DM(v) for v in parts])
        return np.concatenate([np.atleast_1d(np.asarray(v, float)).ravel() for v in parts])

    def control_bounds(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        s = self.u_slice(k)
        return self.lbw[s].copy(), self.ubw[s].copy()

    def set_control_bounds(self, k: int, lo, hi) -> None:
        s = self.u_slice(k)
        self.lbw[s], self.ubw[s] = lo, hi

    def state_bounds(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        s = self.x_slice(k)
        return self.lbw[s].copy(), self.ubw[s].copy()

    def shift_indices(self, n: int) -> tuple[list, list, list]:
        """Index maps for a shift by ``n`` intervals: new[i] = old[map[i]] for the
        primal w, the bound multipliers lam_w and the constraint multipliers lam_g.

        Primal: stage k takes z_{k+n} and u_{k+n}; past the end the last state and
        control are repeated.  Multipliers: stage k (its z, u and constraints) takes
        stage min(k + n, N - 1)'s; the initial-state and terminal rows keep theirs.
        """
        N = self.N
        iw, ilw, ig = [], [], []
        for k in range(N + 1):
            iw += list(self._z_index[min(k + n, N)])
            if k < N:
                iw += list(self._u_index[min(k + n, N - 1)])
                src = min(k + n, N - 1)
                ilw += list(self._z_index[src]) + list(self._u_index[src])
        ilw += list(self._z_index[N])
        ig += list(self._g_initial)
        for k in range(N):
            ig += list(self._g_stage[min(k + n, N - 1)])
        ig += list(range(self._g_stage[-1].stop, self.ng))
        return iw, ilw, ig

    def shift(self, w, lam_w, lam_g, n: int, t0=None):
        """The primal and both duals shifted by ``n`` intervals (NumPy arrays or
        CasADi symbols alike), for a receding-horizon warm start.  With ``t0`` (the
        new plan's start time [s]) the last n states are re-simulated from the
        shifted ones with the repeated last control, so the tail has no defects
        (repeating the last state leaves gaps of a few metres, which the solver
        spends iterations closing)."""
        iw, ilw, ig = self.shift_indices(n)
        w_new = w[iw]
        if t0 is not None and n > 0:
            w_new = self._rolled_tail(w_new, n, t0)
        return w_new, lam_w[ilw], lam_g[ig]

    def _rolled_tail(self, w, n: int, t0):
        N, numeric = self.N, isinstance(w, np.ndarray)
        z = [w[self._z_index[k].start:self._z_index[k].stop] for k in range(N + 1)]
        u = [w[self._u_index[k].start:self._u_index[k].stop] for k in range(N)]
        for k in range(max(N - n, 0), N):
            T = self.fixed_time if self.fixed_time is not None else z[k][self._t]
            zk = self.stage_fn(z[k], u[k], t0 + k * T / N)
            z[k + 1] = np.asarray(zk).ravel() if numeric else zk
        parts = [piece for k in range(N + 1) for piece in ([z[k], u[k]] if k < N else [z[k]])]
        return np.concatenate(parts) if numeric else ca.vertcat(*parts)

    def with_initial_state(self, w, x0):
        """w with x_0 replaced by ``x0`` (NumPy or CasADi)."""
        s = self.x_slice(0)
        if isinstance(w, np.ndarray):
            w = w.copy()
            w[s] = x0
            return w
        return ca.vertcat(x0, w[s.stop:]) if s.start == 0 else ca.vertcat(w[:s.start], x0, w[s.stop:])

    # -- packing
    def pack(self, states, controls, t_f=None, previous=None) -> np.ndarray:
        """w from states (N+1, nx), controls (N, nu) and t_f; CasADi columns
        (states nx x N+1, controls nu x N) give a CasADi w.  With ``rate_limit`` z_k carries
        u_{k-1}: ``previous`` for k = 0 (default u_0), controls[k-1] after."""
        if isinstance(states, (ca.SX, ca.MX)):
            parts = []
            for k in range(self.N + 1):
                parts.append(states[:, k])
                if self.n_prev:
                    parts.append(controls[:, k - 1] if k else (controls[:, 0] if previous is None else previous))
                parts += [t_f] if self.fixed_time is None else []
                if k < self.N:
                    parts.append(controls[:, k])
            return ca.vertcat(*parts)
        w = np.zeros(self.nw)
        for k in range(self.N + 1):
            w[self.x_slice(k)] = states[k]
            if self.n_prev:
                w[self.previous_slice(k)] = controls[k - 1] if k else (controls[0] if previous is None else previous)
            if self.fixed_time is None:
                w[self._z_index[k].stop - 1] = t_f
        for k in range(self.N):
            w[self.u_slice(k)] = controls[k]
        return w

    def unpack(self, w):
        w = np.asarray(w).ravel()
        states = np.array([w[self.x_slice(k)] for k in range(self.N + 1)])
        controls = np.array([w[self.u_slice(k)] for k in range(self.N)])
        t_f = self.fixed_time if self.fixed_time is not None else float(w[self._z_index[0].stop - 1])
        return states, controls, t_f
