"""The RH-APF hybrid (Chapter 4): a warm-started receding-horizon NLP with an
APF-shaped cost-to-go, and the APF as fallback, as one control law.

Every ``hybrid.step`` (delta) seconds the law replans:

1. one call of the RH update, a single CasADi Function (:class:`RHUpdate`):
   from the measured state and time it forms the NLP's parameters, shifts the previous plan's primal
   values and both multipliers by delta (the first time, and after a failure, it starts from the APF's
   rollout, formed inside too), solves the NLP (built once with :class:`~apf_ocp.model.transcription.MultipleShooting`),
   returns the first delta seconds of control and a success flag from its own KKT check;
2. those controls are what the law returns while the plan lasts;
3. if the update failed, a warm one is retried once from the APF's rollout
   (``counters['cold_retries']``); if that fails too, ran out of iterations or of its time
   budget, the APF law steers until the next replan (``counters['fallback_steps']``).

With ``hybrid.terminal = "time_to_go"`` (the default) the end game is a minimum-time capture OCP to the goal at rest
(:mod:`apf_ocp.guidance.capture`, ``counters['capture_updates']``), also tried when an RH update fails near the end.
 :func:`~apf_ocp.sim.simulate.simulate` steps the plant; the law never does.

"sound" formulation (fixed horizon h, thrust bounded as acceleration):

    min  phi_a(r(t+h)) + rho/2 |r'(t+h) - v_des(r(t+h))|^2        (Eq. 4.1 + velocity)

v_des is the APF's direction -grad phi/|grad phi| at the speed
min(K |grad phi|, sqrt(2 eta a_brake d)): what the vehicle can still brake from
at distance d with eta (``brake_margin``) of its best deceleration a_brake along
the goal direction (the thrust bound; for the sailboat, from its push circle and
drag: a reachability bound of the local dynamics, as Chapter 5 proposes).  As h
-> 0 the NLP's first control minimises phi_a along the current velocity: steepest
descent, the saturated APF.  As h grows to the time-to-go, the cost-to-go
vanishes at the goal at rest, and the NLP's optimum is the minimum-time OCP's.
With the horizon fixed, T is a constant of the NLP, not a variable.

"thesis" formulation (Listing B.8, motorboat): free final time tf in [0, 30],
delta-v per step bounded by ``thesis_dv_max`` with the step length tf/N free,
terminal constraint at the APF rollout's intermediate state.  The delta-v bound
is not a thrust bound: a short step buys any acceleration, which is why the
thesis's saturated motorboat beats the physical minimum time.
"""
from __future__ import annotations

import time
from dataclasses import asdict

import casadi as ca
import numpy as np

from ..model.discretization import step_function
from ..world.domain import grid_bounds
from ..errors import ScenarioError
from .apf_rollout import apf_plan_guess
from ..world.islands import path_constraints
from ..model.model import compile_model, ground_frame
from ..sim.simulate import MAX_STEPS, Law, run_law
from ..model.transcription import MultipleShooting
from ..world.vehicles import Sailboat
from .apf import APFGuidance
from .capture import Capture
from .rh_update import RHUpdate, planned_control, slew_rate, solver_options
from .rti import RealTimeIteration, rti_qpsol
from .terminal import terminal_constraints, terminal_cost, time_to_go_terms
from .thesis_rh import ThesisRH

#: a failed RH update tries the capture OCP instead of the APF when the last plan's time left was at most this many of its longest plan
RESCUE_WITHIN = 2.0
#: the most APF steps one fallback may take (hybrid.step / apf.dt)
MAX_FALLBACK_STEPS = 1e5


class SoundRH(RHUpdate):
    """The fixed-horizon NLP of the sound formulation and its update Function (built once)."""

    def __init__(self, scenario):
        tic = time.perf_counter()
        hyb = scenario.hybrid
        self.scenario = scenario
        self.planner = compile_model(scenario, knowledge_scale=hyb.knowledge_scale)
        vehicle = scenario.vehicle
        if not vehicle.has_velocity_state:
            raise ScenarioError("the hybrid needs a motorboat or a sailboat", "vehicle.type", scenario.source)
        self.relaxation = vehicle.relaxation(scenario.wind)
        if isinstance(vehicle, Sailboat) and self.relaxation is None:  # over sail angles it stalls at zero push
            varies = scenario.wind is not None and scenario.wind.varies
            raise ScenarioError("the hybrid plans the sailboat over its whole push circle: it needs a steady, uniform wind"
                                + (" (this one varies)" if varies else " and vehicle.sail_half_range_deg = 90"),
                                "wind" if varies else "vehicle.sail_half_range_deg", scenario.source)
        self.nx = nx = len(vehicle.states)
        x, planner, t = ca.SX.sym("x", nx), self.planner, ca.SX.sym("t")
        if self.relaxation is not None:  # plan over the convexified sail set, map back
            nu = len(self.relaxation.controls)
            w, cur = ca.SX.sym("w", nu), planner.planner_current(x[:2], t)
            dyn = ca.Function("relaxed", [x, w, t], [self.relaxation.dynamics(x, w, (cur[0], cur[1]))])
            lbu, ubu, path = self.relaxation.lbu, self.relaxation.ubu, self.relaxation.path
        else:
            nu = len(vehicle.controls)
            dyn = planner.planner_dynamics
            lbu, ubu = vehicle.control_bounds(scenario.wind)
            path = vehicle.path_constraints
        step = step_function(dyn, 2, "rh_step")

        terms = time_to_go_terms(scenario, planner, self.relaxation)  # one field evaluation for cost and constraints
        #: the latest time [s] the terminal's field covers (a current that changes in time), else None
        self.field_until = None if terms is None or terms.field.steady else float(terms.field.t[-1])
        cost_to_go = terminal_cost(scenario, planner, self.relaxation, terms)

        def progress(xk, p):  # distance to go along the plan [m / (10 m/s)]: arriving earlier is cheaper
            return hyb.progress_weight * 0.1 * ca.sqrt(ca.sumsqr(xk[:2] - p[nx:nx + 2]) + 1e-2)

        lbx, ubx = grid_bounds(planner.planner_grids, nx)  # nodes on the planner's data and between the banks:
        if scenario.width is not None:  # the plant ends a run at a bank, so a measured state is never beyond one
            lbx[1], ubx[1] = max(lbx[1], 0.0), min(ubx[1], scenario.width)
        opts, islands = solver_options(hyb), path_constraints(scenario.islands, step, margin=scenario.mission.island_margin)
        #: the planned control's largest change [control units / s] (hybrid.rate_limit), or None
        self.slew = slew_rate(scenario, self.relaxation)
        self.nlp = MultipleShooting(step, nx, nu, hyb.nodes, lbu=lbu, ubu=ubu, path=path, lbx=lbx, ubx=ubx,
                                    state_path=islands, rate_limit=self.slew,
                                    terminal="free", terminal_cost=cost_to_go, fixed_time=hyb.horizon,
                                    terminal_path=terminal_constraints(scenario, planner, self.relaxation, terms),
                                    stage_cost=progress if hyb.progress_weight > 0 else None,
                                    solver=hyb.solver, solver_options=opts, max_iter=hyb.max_iter, tol=1e-6)
        if hyb.terminal == "time_to_go":  # its plans ride a braking constraint: an adaptive barrier takes a
            self.nlp.warm_ipopt = {"mu_strategy": "adaptive"}  # third fewer warm iterations (docs/time_to_go.md)
            xN, pN = ca.SX.sym("xN", nx), ca.SX.sym("p", self.nlp.np)
            self.time_left = ca.Function("time_left", [xN, pN], [cost_to_go(xN, pN)])
            self.capture = Capture(scenario, step, nx, nu, lbu=lbu, ubu=ubu, path=path, lbx=lbx, ubx=ubx,
                                   state_path=islands, relaxation=self.relaxation, rate_limit=self.slew,
                                   terminal_map=ground_frame(self.planner, nx) if vehicle.has_velocity_state else None)
        self.guess = apf_plan_guess(APFGuidance(self.planner).function, self.planner, self.nlp, hyb.dt,
                                    self.relaxation)
        self.rti = RealTimeIteration(self.nlp, self.parameters(np.zeros(nx))[nx:2 * nx],
                                     rti_qpsol(hyb.qpsol)) if hyb.scheme == "rti" else None
        self.function = self._build_function()
        self.build_s = time.perf_counter() - tic

    def parameters(self, x, t=0.0, previous=None):
        """p = [x, goal at rest, (u_prev,) t] (NumPy; the update Function forms the same inside);
        ``previous`` the last applied control in the NLP's control space (default 0)."""
        return self.nlp.parameter_vector(np.asarray(x, float), list(self.scenario.goal) + [0.0] * (len(x) - 2), t,
                                         previous)

    def first_guess(self, x, t=0.0, previous=None) -> np.ndarray:
        """The APF's rollout in the planner's model over the horizon (the cold
        branch of the update forms the same inside)."""
        return np.asarray(self.guess(x, t, np.zeros(self.nlp.n_prev) if previous is None else previous)).ravel()

    def _build_function(self) -> ca.Function:
        nlp, hyb, nx = self.nlp, self.scenario.hybrid, self.nx
        n = hyb.applied
        x, w_in, t = ca.MX.sym("x", nx), ca.MX.sym("w", nlp.nw), ca.MX.sym("t")
        lam_w_in, lam_g_in = ca.MX.sym("lam_w", nlp.nw), ca.MX.sym("lam_g", nlp.ng)
        goal = ca.DM(list(self.scenario.goal) + [0.0] * (nx - 2))
        # the control applied last: the plan's u_{n-1}, carried at z_n (a cold call's caller writes it there)
        previous = w_in[nlp.previous_slice(n)]
        p = nlp.parameter_vector(x, goal, t, previous)
        bounds = dict(p=p, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
        w_shift, lw_shift, lg_shift = nlp.shift(w_in, lam_w_in, lam_g_in, n, t0=t)

        def cold():  # from the APF's rollout: the update needs no guess from outside
            return nlp.solver(x0=self.guess(x, t, previous), **bounds)

        def full_warm(xs, ws, lws, lgs, ts):
            box = {k: v for k, v in bounds.items() if k != "p"}
            return nlp.warm_solver()(x0=nlp.with_initial_state(ws, xs), lam_x0=lws, lam_g0=lgs,
                                     p=nlp.parameter_vector(xs, goal, ts, w=ws), **box)

        def warm():
            if self.rti is not None:  # hybrid.scheme = "rti": one SQP step, the full solve its fallback
                return self.rti.update(x, t, w_shift, lw_shift, lg_shift, full_warm)
            return full_warm(x, w_shift, lw_shift, lg_shift, t)

        def applied_u(w):
            cols = [w[nlp.u_slice(k)] for k in range(n)]
            if self.relaxation is not None:
                cols = [self.relaxation.control_map(c) for c in cols]
            return ca.horzcat(*cols)

        def applied_dt(w):
            return ca.DM.ones(n) * hyb.dt

        function = self._compile(applied_u, applied_dt, p, w_in, lam_w_in, lam_g_in, x, t, warm, cold)
        if self.rti is not None:  # the same warm update in two calls: the preparation apart from the feedback
            prep = self.rti.prepare
            data = [ca.MX.sym(prep.name_out(i), prep.sparsity_out(i)) for i in range(prep.n_out())]
            self.rti_prepare = ca.Function("rh_rti_prepare", [w_in, lam_w_in, lam_g_in, t], [
                w_shift, lw_shift, lg_shift, *self.rti.prepare(w_shift, lg_shift, t)])
            wb, lwb, lgb = ca.MX.sym("w_bar", nlp.nw), ca.MX.sym("lw_bar", nlp.nw), ca.MX.sym("lg_bar", nlp.ng)
            sol = self.rti.update(x, t, wb, lwb, lgb, full_warm, data)
            self.rti_feedback = ca.Function("rh_rti_feedback", [x, t, wb, lwb, lgb, *data], [
                applied_u(sol["x"]), applied_dt(sol["x"]), sol["x"], sol["lam_x"], sol["lam_g"], sol["ok"],
                sol["viol"], sol["dual"], sol["rti_step"],
                self._time_left_of(sol["x"], nlp.parameter_vector(x, goal, t, w=wb))])
        return function

    def _time_left_of(self, w, p):
        """The time left after plan w's horizon (``time_left`` at its x_N), 0 without a time-to-go terminal."""
        return self.time_left(w[self.nlp.x_slice(self.nlp.N)], p) if self.time_left is not None else ca.MX(0)


class HybridGuidance(Law):
    """The RH-APF hybrid as a law ``law(t, x) -> u`` (see the module docstring): it
    keeps the current plan's controls and replans when they run out."""

    stops_at_goal = True

    def __init__(self, scenario, functions=None):
        self.scenario = scenario
        tic = time.perf_counter()
        if not scenario.vehicle.has_velocity_state:
            raise ScenarioError("the hybrid needs a motorboat or a sailboat", "vehicle.type", scenario.source)
        fallback_steps = scenario.hybrid.step / scenario.apf.dt
        if fallback_steps > MAX_FALLBACK_STEPS or scenario.mission.t_max / scenario.apf.dt > MAX_STEPS:
            raise ScenarioError(f"the APF fallback would take {fallback_steps:.3g} steps of apf.dt = "
                                f"{scenario.apf.dt:g} s per hybrid step (at most {MAX_FALLBACK_STEPS:g}) and "
                                f"{scenario.mission.t_max / scenario.apf.dt:.3g} in a run (at most {MAX_STEPS:.0e})",
                                "apf.dt", scenario.source)
        functions = functions or {}
        self.plant = compile_model(scenario)
        self.apf = APFGuidance(self.plant, function=functions.get("apf_law"))
        self.rh = ThesisRH(scenario) if scenario.hybrid.formulation == "thesis" else SoundRH(scenario)
        if "rh_update" in functions:  # e.g. generated C (apf_ocp.codegen)
            self.rh.function = functions["rh_update"]
        self.build_s = time.perf_counter() - tic
        self.counters = {"updates": 0, "fallback_steps": 0, "nlp_failures": 0, "over_budget": 0,
                         "cold_retries": 0, "capture_updates": 0, "capture_failures": 0, "capture_rescues": 0}
        if getattr(self.rh, "field_until", None) is not None:  # plans that end past the field's time axis
            self.counters["past_field_span"] = 0
        if self.rh.rti is not None:  # what the real-time iteration did: steps taken, full solves instead
            self.counters.update(rti_steps=0, rti_held=0, rti_fallbacks=0, capture_rti_steps=0, capture_rti_fallbacks=0)
        self._left = None  # the time left after the last plan's horizon [s] (time-to-go terminal)
        self.compute_times = []
        self.feedback_times = []  # per update, measurement to control [s]: the compute less the next one's preparation
        self._ready = None
        self.iterations = 0
        self.hold = scenario.hybrid.dt
        self._previous = None  # (w, lam_w, lam_g) of the last successful plan
        # hybrid.scheme = "rti" in Python: (t, QP data) of the next warm update, prepared after a plan
        self._split, self._prepared = self.rh.rti is not None and "rh_update" not in functions, None
        self._time_left = None  # rti_feedback's time left after its plan's horizon [s]
        self._plan = []        # controls still to apply: (u, hold, u in the NLP's controls), or None for an APF step
        self._applied = np.zeros(self.rh.nlp.n_prev) if isinstance(self.rh, SoundRH) else None  # last u, NLP space
        self.plans = []        # every successful plan's positions, for figures: {t, x, y}

    def update(self, t, x):
        """Replan from state x: the capture OCP in the end game (time-to-go terminal), else one
        call of the RH update Function (and a cold retry of a failed warm one); the plan's
        controls, or APF steps lasting one hybrid step when the update failed."""
        tic = time.perf_counter()  # the whole update: guesses and solves
        self.counters["updates"] += 1
        if "past_field_span" in self.counters and t + self.scenario.hybrid.horizon > self.rh.field_until:
            self.counters["past_field_span"] += 1  # the terminal reads the field's last slice, as if steady
        self._ready = None  # when the controls were known, if work for the next update followed
        plan = self._capture(t, x, tic)
        if plan is None:
            plan = self._replan(t, x, tic)
        toc = time.perf_counter()
        self.compute_times.append(toc - tic)
        self.feedback_times.append((self._ready or toc) - tic)
        return plan

    def _replan(self, t, x, tic):
        rh, hyb = self.rh, self.scenario.hybrid
        if self._previous is None:
            args, warm = (np.zeros(rh.nlp.nw), np.zeros(rh.nlp.nw), np.zeros(rh.nlp.ng)), 0
            if self._applied is not None and len(self._applied):  # the update reads u_prev where a shift finds it
                args[0][rh.nlp.previous_slice(hyb.applied)] = self._applied
        else:
            args, warm = self._previous, 1
        u, dt, w, lam_w, lam_g, ok = self._solve(x, args, warm, t)
        if not ok and warm and rh.warm_starts:  # a warm start can lead the solver astray: once more, cold
            self.counters["cold_retries"] += 1
            warm = 0
            u, dt, w, lam_w, lam_g, ok = self._solve(x, args, warm, t)
        if not ok:
            self.counters["nlp_failures"] += 1
            rescue = self._capture(t, x, tic, rescue=True)  # near the end its terminal rows may no longer hold
            return rescue if rescue is not None else self._fallback()
        if time.perf_counter() - tic > hyb.time_budget_s:
            self.counters["over_budget"] += 1
            return self._fallback()
        planned = rh.nlp.unpack(np.asarray(w).ravel())[1]  # in the NLP's controls: the next plan's u_prev
        plan = [(uk, hk, planned[k]) for k, (uk, hk) in enumerate(zip(np.asarray(u).T, np.asarray(dt).ravel()))]
        self._ready = time.perf_counter()  # the controls are known: the rest is for the next update
        self._previous = (np.asarray(w).ravel(), np.asarray(lam_w).ravel(), np.asarray(lam_g).ravel())
        states = rh.nlp.unpack(self._previous[0])[0]
        if rh.time_left is not None:  # rti_feedback returns it; rh_update does not
            left = self._time_left
            if left is None:
                left = rh.time_left(states[-1], rh.parameters(x, t, self._applied))
            self._left = float(left)
        self.plans.append({"t": float(t), "x": states[:, 0].tolist(), "y": states[:, 1].tolist()})
        if self._split:  # hybrid.scheme = "rti": the next warm update's preparation
            t_next = t + sum(item[1] for item in plan)
            self._prepared = (t_next, rh.rti_prepare(*self._previous, t_next))
        return plan

    def _fallback(self):
        """One hybrid step of APF steps (None items), and no plan to warm-start from."""
        self._previous = self._prepared = None
        self.counters["fallback_steps"] += 1
        return [None] * max(1, int(round(self.scenario.hybrid.step / self.scenario.apf.dt)))

    def _capture(self, t, x, tic, rescue=False):
        """The capture OCP's controls (apf_ocp/guidance/capture.py) once the last plan left at
        most ``capture.within`` [s] after its end, or (``rescue``: the RH NLP just failed) once the
        last successful plan's time left fits in the capture's span, else None (the fixed-horizon
        NLP steers, cold: the law has left its plan)."""
        capture, hyb = self.rh.capture, self.scenario.hybrid
        if capture is None:
            return None
        if rescue:  # the RH NLP failed: its braking rows may no longer hold from here, the capture's may
            if capture.last is not None or self._left is None or self._left > RESCUE_WITHIN * capture.t_max:
                return None
            self.counters["capture_rescues"] += 1
            if self._previous is None:
                self._previous = (self.rh.first_guess(x, t, self._applied), None, None)
        elif capture.last is None and (self._left is None or self._previous is None or self._left > capture.within):
            return None
        p, controls, iterations = capture.aim(self.scenario, self.rh.parameters(x, t, self._applied)), None, 0
        if capture.rti is not None and capture.last is not None:  # hybrid.scheme = "rti": SQP steps first
            controls = capture.rti_step(p)
            self.counters["capture_rti_steps" if controls is not None else "capture_rti_fallbacks"] += 1
        if controls is None:
            w0 = capture.guess(x, self._previous and self._previous[0], self.rh.nlp, self._left or 0.0, self._applied)
            controls, iterations = capture.solve(p, w0)
        self.iterations += iterations
        self._previous, self._left = None, None  # a failed rescue is not tried again before the next plan
        if controls is None:
            self.counters["capture_failures"] += 1
            return None
        if time.perf_counter() - tic > hyb.time_budget_s:
            self.counters["over_budget"] += 1
            capture.last = None
            return self._fallback()
        self._ready = time.perf_counter()
        capture.prepare(t + sum(dt for _, dt in controls))  # the next update's QP, before the plan is applied
        planned = capture.nlp.unpack(capture.last)[1]  # in the NLP's controls: u_prev after each
        controls = [(uk, hk, planned[k]) for k, (uk, hk) in enumerate(controls)]
        self.counters["capture_updates"] += 1
        states = capture.nlp.unpack(capture.last)[0]
        self.plans.append({"t": float(t), "x": states[:, 0].tolist(), "y": states[:, 1].tolist()})
        return controls

    def _solve(self, x, args, warm, t):
        """One call of the RH update: (u, dt, w, lam_w, lam_g, ok); its iterations are counted."""
        prepared, self._prepared, function, self._time_left = self._prepared, None, self.rh.function, None
        stepped = False  # an accepted RTI step: one QP, no NLP iterations
        try:
            if warm and prepared is not None and abs(prepared[0] - t) < 1e-6:  # the feedback phase only
                function = self.rh.rti_feedback
                u, dt, w, lam_w, lam_g, ok, *rest = function(x, t, *prepared[1])
                self._time_left = rest[3]
            else:
                u, dt, w, lam_w, lam_g, ok, *rest = function(x, *args, warm, t)
            ok = bool(int(ok))
            if warm and len(rest) > 2:  # hybrid.scheme = "rti": the update's rti_step flag
                stepped = (steps := int(rest[2])) != 0  # SQP steps to an accepted plan; -1 the last held; 0 full solve
                self.counters["rti_steps" if steps > 0 else "rti_fallbacks"] += 1
                self.counters["rti_held"] += steps < 0
        except RuntimeError:
            u = dt = w = lam_w = lam_g = None
            ok = False
        if not stepped:
            stats = self.rh.solver_stats(warm) if function is self.rh.function else self.rh.rti.fallback_stats()
            self.iterations += int(stats.get("iter_count", 0))
        return u, dt, w, lam_w, lam_g, ok

    def warnings(self):
        c = self.counters
        out = [f"the RH update failed or ran over its budget {c['fallback_steps']} of {c['updates']} times; the APF "
               "steered instead"] if c["fallback_steps"] else []
        if c.get("past_field_span"):
            out.append(f"{c['past_field_span']} of {c['updates']} plans ended after the time-to-go field's last time "
                       f"({self.rh.field_until:.4g} s): their terminal read the current there as steady")
        return out

    def __call__(self, t, x):
        if not self._plan:
            self._plan = self.update(t, x)
        item = self._plan.pop(0)
        if item is None:  # APF fallback, on the measured state
            self.hold = self.apf.hold
            u = self.apf(t, x)
        else:
            u, self.hold, planned = item
            u = np.asarray(u, float)
        if self._applied is not None and len(self._applied):  # the rate limit's u_{-1} of the next plan
            self._applied = (np.asarray(planned, float) if item is not None
                             else planned_control(self.scenario, self.rh.relaxation, self.rh.nlp, u))
        return u


def run_hybrid(scenario, progress=None, functions=None, **options):
    """``solve(scenario, "hybrid")``; ``functions`` may hold ``rh_update`` and ``apf_law``."""
    if options:
        raise ScenarioError(f"unknown option(s) for method hybrid: {', '.join(sorted(options))}", source="<python>")
    law = HybridGuidance(scenario, functions)
    result = run_law("hybrid", law.plant, law, law.build_s, progress, {"hybrid": asdict(scenario.hybrid)})
    result.extra["plans"] = law.plans  # the plan of each replanning (positions), for the animation
    result.extra["feedback_median_s"] = float(np.median(law.feedback_times)) if law.feedback_times else 0.0
    return result
