"""The hybrid's end game with the time-to-go terminal: a short minimum-time OCP to the
goal at rest (dual-mode receding horizon, after Michalska and Mayne 1993).

Far from the goal the fixed-horizon NLP minimises the time still needed after its
horizon.  Near the goal that cost is flat (a plan that reaches the goal early has nothing
left to minimise) and its estimate is coarsest, and plans dither about the goal.  So once
the time left after the horizon is at most ``CAPTURE_WITHIN`` horizons, the law solves
this OCP instead: the same discrete model, bounds and islands, N intervals of a free
length T <= ``CAPTURE_T_MAX`` horizons, and the state at T pinned to the goal at rest (under
``finish = "line"``: on the finish line, moving onto it at a quarter of ``speed_tol``, since the
plant ends the run there).
Each update re-solves it from the measured state, seeded with the last capture plan (or,
the first time, the fixed-horizon plan); when it fails, the law goes back to the
fixed-horizon NLP.  Its first whole intervals covering ``hybrid.step`` are applied, each
for T/N; within the last step the whole plan is.

With ``hybrid.scheme = "rti"`` the updates after the first take SQP steps first (at most
RTI_MAX_STEPS, :class:`~apf_ocp.guidance.rti.RealTimeIteration`, on the QP condensed with T_0 a
variable) from the last plan re-timed to the next update (:meth:`Capture.retimed`), prepared right
after the plan is made (:meth:`Capture.prepare`); when no step passes the RTI bounds the update is
the full solve above.  (SQP steps for the first capture plan too, from its guess, were tried: they
passed the RTI bounds after 2-3 steps, and CAPTURE_FIRST_TOL-like bounds of 1e-2 after 3, but the
end games that followed were worse: t_f 17.048 s instead of 16.987 s on the Table 3.1 sailboat at
U_max = 5, and two or three failed capture solves on island.toml.)
"""
from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from ..model.transcription import MultipleShooting
from .rh_update import KKT_DUAL_TOL, KKT_PRIMAL_TOL
from .terminal import stopping_time
from .rti import RTI_DUAL_TOL, RTI_PRIMAL_TOL, RealTimeIteration, rti_qpsol, stage_spans

#: switch to the capture OCP when the plan's time left after its horizon is at most this many horizons
CAPTURE_WITHIN = 1.0
#: the capture OCP's final time is at most this many horizons
CAPTURE_T_MAX = 3.0
#: the capture's spans (CAPTURE_WITHIN, CAPTURE_T_MAX) grow with the vehicle's stopping time from its
#: terminal field's speed V, V / a- (a- its deceleration along the start-goal line), beyond this many
#: horizons: 5.4 and 4.2 horizons for the thesis motorboat and the Table 3.1 sailboat (unchanged), 11.9
#: for the 0.4 m/s^2 motorboat of tidal_strait.toml, whose 6 s capture could not stop it from 3.6 m/s
CAPTURE_STOP_HORIZONS = 6.0
#: under ``finish = "line"`` the capture plan ends on the line moving onto it at this fraction of speed_tol
CROSSING_SPEED = 0.25


def towards_goal(scenario) -> float:
    """+1 when the goal lies at or above the start in y, else -1."""
    return 1.0 if scenario.goal[1] >= scenario.start[1] else -1.0


def finish_line(scenario) -> float | None:
    """The y [m] at which the plant ends a run under ``finish = "line"`` (``finish_tol``
    short of the goal's y, on the start's side), else None.  A plan that ends at rest there
    ends the run by the goal test (within ``goal_tol`` at most ``speed_tol``), or at the line."""
    mission = scenario.mission
    if mission.finish != "line":
        return None
    return scenario.goal[1] - towards_goal(scenario) * mission.finish_tol


def capture_scale(scenario) -> float:
    """k >= 1 [-]: the capture engages within k CAPTURE_WITHIN horizons, k = V / (a- CAPTURE_STOP_HORIZONS h)
    where that exceeds 1 (:func:`stopping_time`)."""
    return max(1.0, stopping_time(scenario) / (CAPTURE_STOP_HORIZONS * scenario.hybrid.horizon))


class Capture:
    """The capture OCP (module docstring) over the fixed-horizon NLP's model ``step``."""

    def __init__(self, scenario, step, nx, nu, *, lbu, ubu, path, lbx, ubx, state_path, relaxation=None,
                 terminal_map=None, rate_limit=None):
        tic = time.perf_counter()
        hyb = scenario.hybrid
        self.hyb, self.relaxation = hyb, relaxation
        scale = capture_scale(scenario)
        #: the capture engages once the plan's time left after its horizon is at most this [s]
        self.within, self.t_max = CAPTURE_WITHIN * scale * hyb.horizon, CAPTURE_T_MAX * hyb.horizon
        if scale > 1:  # a boat that takes many horizons to stop: its capture may need that long
            self.t_max = max(CAPTURE_T_MAX * scale * hyb.horizon, stopping_time(scenario) + hyb.horizon)
        lbx, ubx = list(lbx), list(ubx)
        line = finish_line(scenario)
        if line is not None:  # the plant ends the run there: no plan may pass the line and come back
            if towards_goal(scenario) > 0:
                ubx[1] = min(ubx[1], line)
            else:
                lbx[1] = max(lbx[1], line)
        self.nlp = MultipleShooting(step, nx, nu, hyb.nodes, lbu=lbu, ubu=ubu, path=path, lbx=lbx, ubx=ubx,
                                    state_path=state_path, terminal="fixed", t_min=hyb.dt,
                                    t_max=self.t_max, solver="ipopt",
                                    solver_options={"ipopt": {"max_wall_time": hyb.time_budget_s}},
                                    max_iter=hyb.max_iter, tol=1e-6, terminal_map=terminal_map,
                                    rate_limit=rate_limit)
        self.kkt = self.nlp.kkt_function()
        self.nlp.solver_for("seeded")  # built now, so that no update pays for it
        self.last = None  # the last capture plan's w, or None when the law is not capturing
        self.multipliers = None  # its (lam_w, lam_g)
        self.applied = 0  # how many of its intervals the law applies
        self.rti = self.prepared = None
        if hyb.scheme == "rti":
            p0 = self.nlp.parameter_vector(np.zeros(nx), list(scenario.goal) + [0.0] * (nx - 2), 0.0)
            self.rti = RealTimeIteration(self.nlp, self.aim(scenario, p0)[nx:2 * nx], rti_qpsol(hyb.qpsol))
            self.steps = self.rti.steps_function(self.kkt)  # SQP steps to the RTI's bounds (rti.py)
            nlp = self.nlp  # the re-timing of the last plan (retimed_plan), compiled: no update pays for it
            w, lw, lg, n = ca.SX.sym("w", nlp.nw), ca.SX.sym("lam_w", nlp.nw), ca.SX.sym("lam_g", nlp.ng), ca.SX.sym("n")
            self._retime = ca.Function("capture_retimed", [w, lw, lg, n],
                                       list(retimed_plan(nlp, self.rti.stage_rows, w, lw, lg, n, hyb.dt)))
        self.build_s = time.perf_counter() - tic

    def guess(self, x, plan_w, plan_nlp, time_left: float, previous=None) -> np.ndarray:
        """w0 (:func:`capture_guess`): the last capture plan, else the fixed-horizon plan ``plan_w`` of
        ``plan_nlp``; ``previous`` the control applied last (with a rate limit)."""
        return capture_guess(self, plan_nlp, x, self.last, self.last is not None, plan_w, time_left, previous)

    @staticmethod
    def aim(scenario, p) -> np.ndarray:
        """p with the goal moved to where the plant ends the run: under ``finish = "line"``
        the goal's point on the finish line, reached moving onto it at CROSSING_SPEED of
        ``speed_tol`` (and no faster along it), so that the plan crosses the line at its end,
        not while it still slides towards the goal along it."""
        p, line = np.array(p, float), finish_line(scenario)
        if line is not None:
            nx = len(scenario.vehicle.states)
            p[nx + 1] = line
            if scenario.vehicle.has_velocity_state:
                p[nx + 2], p[nx + 3] = 0.0, towards_goal(scenario) * CROSSING_SPEED * scenario.mission.speed_tol
        return p

    def solve(self, p, w0):
        """(controls [(u, dt), ...] to apply, or None when the solve fails the same KKT check
        as the RH update; its iterations)."""
        sol = self.nlp.solve(p, w0, seeded=True)  # measured: warm multipliers made the end game worse
        controls = self._accepted(p, sol.w, sol.lam_w, sol.lam_g, KKT_PRIMAL_TOL, KKT_DUAL_TOL)
        return controls, sol.iterations

    def _accepted(self, p, w, lam_w, lam_g, primal_tol, dual_tol):
        """The plan's controls to apply when w passes the KKT check within the bounds (and w becomes
        the last plan), else None (and there is no last plan)."""
        w, lam_w, lam_g = (np.asarray(v, float).ravel() for v in (w, lam_w, lam_g))
        viol, dual = (float(v) for v in self.kkt(w, p, lam_w, lam_g))
        self.prepared = None
        if not (np.all(np.isfinite(w)) and viol <= primal_tol and dual <= dual_tol):
            self.last = self.multipliers = None
            return None
        self.last, self.multipliers = w, (lam_w, lam_g)
        states, controls, t_f = self.nlp.unpack(w)
        controls = controls if self.relaxation is None else self.relaxation.to_controls(controls)
        dt = t_f / self.nlp.N
        n = self.nlp.N if t_f <= self.hyb.step + 1e-9 else max(1, math.ceil(self.hyb.step / dt - 1e-9))
        self.applied = min(n, self.nlp.N)
        return [(np.asarray(controls[k], float), dt) for k in range(self.applied)]

    def retimed(self):
        """The last plan (w, lam_w, lam_g) moved to the next update (:func:`retimed_plan`, compiled once
        in __init__ as a Function of (w, lam_w, lam_g, applied): on DM numbers, element by element, it took 10 ms)."""
        return tuple(np.asarray(v, float).ravel() for v in self._retime(self.last, *self.multipliers, self.applied))

    def prepare(self, t_next: float) -> None:
        """The RTI's preparation for the update at ``t_next`` [s]: the QP at the re-timed last plan."""
        if self.rti is None or self.last is None or self.applied >= self.nlp.N:
            self.prepared = None
            return
        w, lam_w, lam_g = self.retimed()
        self.prepared = (t_next, w, lam_w, lam_g, self.rti.prepare(w, lam_g, t_next))

    def rti_step(self, p):
        """The RTI's SQP steps at p = [x, goal, u_prev, t] (:meth:`RealTimeIteration.steps_function`, at most
        RTI_MAX_STEPS) from the last plan re-timed (:meth:`prepare`): the controls when a step passes the RTI
        bounds, else None (the law then solves in full from :meth:`guess`; the last plan is kept for it)."""
        nx, t = self.nlp.nx, float(p[-1])
        if self.prepared is None or abs(self.prepared[0] - t) > 1e-9:
            self.prepare(t)
        if self.prepared is None:
            return None
        _, w_bar, lam_w_bar, lam_g_bar, data = self.prepared
        w, lam_w, lam_g, ok = self.steps(p[:nx], p, w_bar, lam_w_bar, lam_g_bar, *data)[:4]
        if not int(ok):
            self.prepared = None
            return None
        last, multipliers, applied = self.last, self.multipliers, self.applied
        controls = self._accepted(p, w, lam_w, lam_g, RTI_PRIMAL_TOL, RTI_DUAL_TOL)
        if controls is None:
            self.last, self.multipliers, self.applied = last, multipliers, applied
        return controls

def final_time_index(nlp) -> int:
    """Where T (the free final time, the last entry of z_0) lies in w."""
    return nlp.u_slice(0).start - 1


def _columns(nlp, w, x=None):
    """(states, controls) of w as CasADi columns, x_0 replaced by ``x`` when given."""
    states = [w[nlp.x_slice(k)] for k in range(nlp.N + 1)]
    if x is not None:
        states[0] = x
    return states, [w[nlp.u_slice(k)] for k in range(nlp.N)]


def _packed(nlp, states, controls, t_f, previous, symbolic):
    """nlp.pack of CasADi columns: CasADi when ``symbolic``, else NumPy."""
    if symbolic:
        return nlp.pack(ca.horzcat(*states), ca.horzcat(*controls), t_f, previous)
    rows = [np.asarray(ca.DM(v), float).ravel() for v in states], [np.asarray(ca.DM(v), float).ravel() for v in controls]
    return nlp.pack(np.array(rows[0]), np.array(rows[1]), float(t_f),
                    None if previous is None else np.asarray(ca.DM(previous), float).ravel())


def capture_guess(capture, plan_nlp, x, w_last, has_last, w_plan, left, previous=None):
    """The capture OCP's w0 from the measured state ``x`` (numbers, or CasADi symbols for generated C):
    the last capture plan ``w_last`` with its final time less one hybrid step (at least hybrid.dt) when
    ``has_last``, else the fixed-horizon plan ``w_plan`` of ``plan_nlp`` stretched to its horizon plus
    ``left`` [s], the time left after it (at most the capture's t_max); ``previous`` u_{-1}."""
    nlp, hyb = capture.nlp, capture.hyb
    symbolic = any(isinstance(v, (ca.SX, ca.MX)) for v in (x, w_last, has_last, w_plan, left, previous))

    def from_last():
        T = ca.fmax(w_last[final_time_index(nlp)] - hyb.step, hyb.dt)
        return _packed(nlp, *_columns(nlp, w_last, x), T, previous, symbolic)

    def stretched():
        T = ca.fmin(hyb.horizon + ca.fmax(left, 0.0), capture.t_max)
        return _packed(nlp, *_columns(plan_nlp, w_plan, x), T, previous, symbolic)
    if symbolic:
        return ca.if_else(has_last, from_last(), stretched())
    x = ca.DM(np.asarray(x, float).ravel())
    if has_last:
        w_last = ca.DM(np.asarray(w_last, float).ravel())
        return from_last()
    w_plan = ca.DM(np.asarray(w_plan, float).ravel())
    return stretched()


def retimed_plan(nlp, stage_rows, w, lam_w, lam_g, applied, dt_min):
    """A capture plan (w, lam_w, lam_g) moved to the next update after its ``applied`` (n) intervals, for
    numbers (NumPy out) and CasADi symbols (n too): T' = max(T (N - n)/N, dt_min), node k at the old
    fractional node j_k = min(n + k T'/T, N) (states linearly interpolated, as hat functions of j_k so
    that a symbolic n needs no branch), controls of the interval holding the new one's midpoint,
    multipliers of the nearest old stage (j_k rounded half to even) but the initial-state and terminal rows';
    u_{-1} the last applied control, u_{n-1}."""
    symbolic = isinstance(w, (ca.SX, ca.MX))
    W, LW, LG = ((v if symbolic else ca.DM(np.asarray(v, float).ravel())) for v in (w, lam_w, lam_g))
    N, n = nlp.N, applied
    states, controls = _columns(nlp, W)
    T = W[final_time_index(nlp)]
    T_new = ca.fmax(T * (N - n) / N, dt_min)
    j = [ca.fmin(n + k * T_new / T, N) for k in range(N + 1)]

    def pick(values, index):  # values[index] for a (symbolic) integer index
        return sum((index == i) * values[i] for i in range(len(values)))
    new_states = [sum(ca.fmax(0, 1 - ca.fabs(jk - i)) * states[i] for i in range(N + 1)) for jk in j]
    new_controls = [pick(controls, ca.fmin(ca.floor((j[k] + j[k + 1]) / 2), N - 1)) for k in range(N)]
    previous = pick(controls, n - 1) if nlp.n_prev else None
    w_new = _packed(nlp, new_states, new_controls, T_new, previous, symbolic)
    spans, initial = stage_spans(nlp), set(nlp.initial_rows)
    rows = [[r for r in stage_rows[k] if r not in initial] for k in range(N)]
    up = [ca.floor(j[k] + 0.5) for k in range(N)]  # round half to even, as NumPy's rint
    source = [ca.fmin(up[k] - (up[k] == j[k] + 0.5) * (ca.fmod(up[k], 2) == 1), N - 1) for k in range(N)]
    lw_new = ca.vertcat(*[pick([LW[spans[i]] for i in range(N)], source[k]) for k in range(N)], LW[spans[N]])
    entries = [LG[r] for r in range(LG.numel())]
    for k in range(N):
        picked = pick([LG[rows[i]] for i in range(N)], source[k])
        for i, r in enumerate(rows[k]):
            entries[r] = picked[i]
    lg_new = ca.vertcat(*entries)
    if symbolic:
        return w_new, lw_new, lg_new
    return w_new, np.asarray(lw_new, float).ravel(), np.asarray(lg_new, float).ravel()
