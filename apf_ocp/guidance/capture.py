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
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..model.transcription import MultipleShooting
from .rh_update import KKT_DUAL_TOL, KKT_PRIMAL_TOL

#: switch to the capture OCP when the plan's time left after its horizon is at most this many horizons
CAPTURE_WITHIN = 1.0
#: the capture OCP's final time is at most this many horizons
CAPTURE_T_MAX = 3.0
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


class Capture:
    """The capture OCP (module docstring) over the fixed-horizon NLP's model ``step``."""

    def __init__(self, scenario, step, nx, nu, *, lbu, ubu, path, lbx, ubx, state_path, relaxation=None,
                 terminal_map=None):
        tic = time.perf_counter()
        hyb = scenario.hybrid
        self.hyb, self.relaxation = hyb, relaxation
        lbx, ubx = list(lbx), list(ubx)
        line = finish_line(scenario)
        if line is not None:  # the plant ends the run there: no plan may pass the line and come back
            if towards_goal(scenario) > 0:
                ubx[1] = min(ubx[1], line)
            else:
                lbx[1] = max(lbx[1], line)
        self.nlp = MultipleShooting(step, nx, nu, hyb.nodes, lbu=lbu, ubu=ubu, path=path, lbx=lbx, ubx=ubx,
                                    state_path=state_path, terminal="fixed", t_min=hyb.dt,
                                    t_max=CAPTURE_T_MAX * hyb.horizon, solver="ipopt",
                                    solver_options={"ipopt": {"max_wall_time": hyb.time_budget_s}},
                                    max_iter=hyb.max_iter, tol=1e-6, terminal_map=terminal_map)
        self.kkt = self.nlp.kkt_function()
        self.nlp.solver_for("seeded")  # built now, so that no update pays for it
        self.last = None  # the last capture plan's w, or None when the law is not capturing
        self.build_s = time.perf_counter() - tic

    def guess(self, x, plan_w, plan_nlp, time_left: float) -> np.ndarray:
        """w0: the last capture plan from the measured state ``x``, its final time less the
        step just applied; else the fixed-horizon plan ``plan_w`` of ``plan_nlp`` stretched
        to its horizon plus ``time_left`` [s]."""
        if self.last is not None:
            states, controls, T = self.nlp.unpack(self.last)
            states = states.copy()
            states[0] = x
            return self.nlp.pack(states, controls, max(T - self.hyb.step, self.hyb.dt))
        states, controls, _ = plan_nlp.unpack(plan_w)
        states = states.copy()
        states[0] = x
        T = min(self.hyb.horizon + max(time_left, 0.0), CAPTURE_T_MAX * self.hyb.horizon)
        return self.nlp.pack(states, controls, T)

    @staticmethod
    def aim(scenario, p) -> np.ndarray:
        """p with the goal moved to where the plant ends the run: under ``finish = "line"``
        the goal's point on the finish line, reached moving onto it at CROSSING_SPEED of
        ``speed_tol`` (and no faster along it), so that the plan crosses the line at its end,
        not while it still slides towards the goal along it."""
        p, line = np.array(p, float), finish_line(scenario)
        if line is not None:
            nx = (len(p) - 1) // 2
            p[nx + 1] = line
            if nx == 4:
                p[nx + 2], p[nx + 3] = 0.0, towards_goal(scenario) * CROSSING_SPEED * scenario.mission.speed_tol
        return p

    def solve(self, p, w0):
        """(controls [(u, dt), ...] to apply, or None when the solve fails the same KKT check
        as the RH update; its iterations)."""
        sol = self.nlp.solve(p, w0, seeded=True)  # measured: warm multipliers made the end game worse
        viol, dual = (float(v) for v in self.kkt(sol.w, p, sol.lam_w, sol.lam_g))
        if not (np.all(np.isfinite(sol.w)) and viol <= KKT_PRIMAL_TOL and dual <= KKT_DUAL_TOL):
            self.last = None
            return None, sol.iterations
        self.last = sol.w
        controls = sol.controls if self.relaxation is None else self.relaxation.to_controls(sol.controls)
        dt = sol.t_f / self.nlp.N
        n = self.nlp.N if sol.t_f <= self.hyb.step + 1e-9 else max(1, math.ceil(self.hyb.step / dt - 1e-9))
        return [(np.asarray(controls[k], float), dt) for k in range(min(n, self.nlp.N))], sol.iterations
