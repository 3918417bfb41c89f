"""The RH-APF hybrid (Chapter 4): a warm-started receding-horizon NLP with an
APF-shaped cost-to-go, and the APF as fallback.

Every step of length delta:

1. the NLP (built once, :class:`~apf_ocp.transcription.MultipleShooting`) is
   solved from the measured state, warm-started from the previous plan shifted
   by delta (the first time, from the APF's rollout);
2. its first delta seconds of control are applied to the plant;
3. if it failed, ran out of iterations or of its time budget, the APF law
   steers for that step instead (``counters['fallback_steps']`` in the result).

"sound" formulation (fixed horizon h, thrust bounded as acceleration):

    min  h + phi_a(r(t+h)) + rho/2 |r'(t+h) - v_des(r(t+h))|^2        (Eq. 4.1 + velocity)

v_des is the APF's direction -grad phi/|grad phi| at the speed
min(K |grad phi|, sqrt(2 eta a_brake d)): what the vehicle can still brake from
at distance d with eta (``brake_margin``) of its best deceleration a_brake along
the goal direction (the thrust bound; for the sailboat, from its push circle and
drag: a reachability bound of the local dynamics, as Chapter 5 proposes).  As h
-> 0 the NLP's first control minimises phi_a along the current velocity: steepest
descent, the saturated APF.  As h grows to the time-to-go, the cost-to-go
vanishes at the goal at rest, and the NLP's optimum is the minimum-time OCP's.

"thesis" formulation (Listing B.8, motorboat): free final time tf in [0, 30],
delta-v per step bounded by ``thesis_dv_max`` with the step length tf/N free,
terminal constraint at the APF rollout's intermediate state.  The delta-v bound
is not a thrust bound: a short step buys any acceleration, which is why the
thesis's saturated motorboat beats the physical minimum time.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from ..model import compile_model, step_function
from ..transcription import MultipleShooting
from ..vehicles import Motorboat, Sailboat
from .apf import APFGuidance


def _braking_accel(scenario, model, r, rdot, goal, relaxation):
    """a_brake: the vehicle's best deceleration along the goal direction e, net of
    the current's own acceleration along the path q = J_U r' (crossing a shear
    the ground velocity changes by itself): thrust spent cancelling q's part
    across e is lost, q's part along -e helps.  a_eff = sqrt(a^2 - |q_perp|^2) - q.e."""
    v = scenario.vehicle
    e = (goal - r) / ca.sqrt(ca.sumsqr(goal - r) + 1e-6)
    q = ca.mtimes(ca.jacobian(model.planner_current(r), r), rdot)
    q_perp = q - ca.dot(q, e) * e
    if isinstance(v, Motorboat):
        a = v.accel_max if math.isfinite(v.accel_max) else 1e6
    else:
        c = ca.DM(relaxation.center)
        # max over the push disk of -w.e is R - c.e; the drag adds D_max along -y
        a = relaxation.radius - ca.dot(c, e) + v.drag_max * ca.fmax(0, e[1])
    a_eff = ca.sqrt(ca.fmax(a ** 2 - ca.sumsqr(q_perp), 0) + 1e-12) - ca.dot(q, e)
    return ca.fmax(a_eff, 0.25 * a)


def desired_velocity(scenario, model, r, rdot, goal, relaxation=None):
    """v_des(r, r'): the APF direction at a speed the vehicle can brake from (SX)."""
    hyb = scenario.hybrid
    grad = model.grad_phi_goal(r, goal)
    ng = ca.sqrt(ca.sumsqr(grad) + 1e-12)
    d = ca.sqrt(ca.sumsqr(r - goal) + 1e-4)
    a = _braking_accel(scenario, model, r, rdot, goal, relaxation)
    speed = ca.fmin(hyb.gain * ng, ca.sqrt(2 * hyb.brake_margin * ca.fmax(a, 1e-3) * d))
    return -grad / ng * speed


class SoundRH:
    """The fixed-horizon NLP of the sound formulation (built once)."""

    def __init__(self, scenario):
        tic = time.perf_counter()
        hyb = scenario.hybrid
        self.scenario = scenario
        self.planner = compile_model(scenario, knowledge_scale=hyb.knowledge_scale)
        vehicle = scenario.vehicle
        if not isinstance(vehicle, (Motorboat, Sailboat)):
            raise ScenarioError("the hybrid needs a motorboat or a sailboat", "vehicle.type", scenario.source)
        self.relaxation = vehicle.relaxation(scenario.wind)
        if isinstance(vehicle, Sailboat) and self.relaxation is None:
            raise ScenarioError("the hybrid plans the sailboat over its whole push circle: it needs wind and "
                                "vehicle.sail_half_range_deg = 90", "vehicle.sail_half_range_deg", scenario.source)
        nx = len(vehicle.states)
        x, planner = ca.SX.sym("x", nx), self.planner
        if self.relaxation is not None:  # plan over the convexified sail set, map back
            nu = len(self.relaxation.controls)
            w = ca.SX.sym("w", nu)
            cur = planner.planner_current(x[:2])
            dyn = ca.Function("relaxed", [x, w], [self.relaxation.dynamics(x, w, (cur[0], cur[1]))])
            lbu, ubu, path = self.relaxation.lbu, self.relaxation.ubu, self.relaxation.path
        else:
            nu = len(vehicle.controls)
            dyn = planner.planner_dynamics
            lbu, ubu = vehicle.control_bounds(scenario.wind)
            path = vehicle.path_constraints
        self.nu = nu
        step = step_function(dyn, 2, "rh_step")

        def ctg(xN, p):
            r = xN[:2]
            g = p[nx:nx + 2]
            v = xN[2:4] + planner.planner_current(r)
            v_des = desired_velocity(scenario, planner, r, v, g, self.relaxation)
            return planner.phi_goal(r, g) + 0.5 * hyb.velocity_weight * ca.sumsqr(v - v_des)

        # No bank bounds: the plant has no banks either, and a measured state beyond
        # one would make every later plan infeasible.
        opts = {"ipopt": {"max_wall_time": hyb.time_budget_s}} if hyb.solver == "ipopt" else None

        def progress(xk, p):  # distance to go along the plan [m / (10 m/s)]: arriving earlier is cheaper
            return hyb.progress_weight * 0.1 * ca.sqrt(ca.sumsqr(xk[:2] - p[nx:nx + 2]) + 1e-2)

        self.nlp = MultipleShooting(step, nx, nu, hyb.nodes, lbu=lbu, ubu=ubu, path=path,
                                    terminal="free", terminal_cost=ctg, fixed_time=hyb.horizon,
                                    stage_cost=progress if hyb.progress_weight > 0 else None,
                                    solver=hyb.solver, solver_options=opts, max_iter=hyb.max_iter, tol=1e-6)
        self.step_fn = step
        self.build_s = time.perf_counter() - tic

    warm_duals = True  # warm-start with the previous plan's multipliers, shifted

    def parameters(self, x):
        return np.concatenate([x, list(self.scenario.goal) + [0.0] * (len(x) - 2)])

    def initial_guess(self, x, previous):
        hyb = self.scenario.hybrid
        n = hyb.applied
        if previous is not None:  # shift the previous plan by one step, repeat its last control
            states = np.vstack([previous.states[n:], np.repeat(previous.states[-1:], n, axis=0)])
            controls = np.vstack([previous.controls[n:], np.repeat(previous.controls[-1:], n, axis=0)])
            states[0] = x
            return self.nlp.pack(states, controls, hyb.horizon)
        # the first time: the APF rollout in the planner's model
        if getattr(self, "_guess_law", None) is None:
            self._guess_law = APFGuidance(self.planner)
        law = self._guess_law
        xs, us = [np.asarray(x, float)], []
        for k in range(hyb.nodes):
            u = law(k * hyb.dt, xs[-1])
            us.append(u)
            xs.append(np.asarray(self.planner.planner_step(xs[-1], u, hyb.dt)).ravel())
        us = np.array(us)
        if self.relaxation is not None:  # the APF's sail angles as pushes
            W, beta = self.scenario.wind.speed, self.scenario.wind.direction
            push = W * np.cos(us[:, 0] - beta)[:, None] * np.c_[np.cos(us[:, 0]), np.sin(us[:, 0])]
            us = np.c_[push, us[:, 1]]
        else:
            lo, hi = self.nlp.lbw[self.nlp._u_index[0].start:self.nlp._u_index[0].stop], \
                self.nlp.ubw[self.nlp._u_index[0].start:self.nlp._u_index[0].stop]
            us = np.clip(us, lo, hi)
        return self.nlp.pack(np.array(xs), us, hyb.horizon)

    def applied_segment(self, sol):
        n = self.scenario.hybrid.applied
        return self.to_controls(sol.controls[:n]), np.full(n, self.scenario.hybrid.dt)

    def shift_duals(self, lam):
        """Multipliers of the previous plan, shifted by one step like its primal values."""
        nlp, n = self.nlp, self.scenario.hybrid.applied
        stage = len(nlp._u_index[0]) + nlp.nz
        lam = np.asarray(lam).copy()
        body = lam[:len(lam) - nlp.nz]
        shifted = np.concatenate([body[n * stage:], np.tile(body[-stage:], n)])
        return np.concatenate([shifted, lam[len(lam) - nlp.nz:]])

    def shift_duals_g(self, lam):
        nlp, n = self.nlp, self.scenario.hybrid.applied
        lam = np.asarray(lam).copy()
        nx = nlp.nx
        stage = (len(lam) - nx) // nlp.N
        body = lam[nx:]
        shifted = np.concatenate([body[n * stage:], np.tile(body[-stage:], n)])
        return np.concatenate([lam[:nx], shifted])

    def to_controls(self, rows):
        return self.relaxation.to_controls(rows) if self.relaxation is not None else np.asarray(rows)


class HybridGuidance:
    """Runs the RH-APF loop (see the module docstring); ``run`` returns a Result."""

    def __init__(self, scenario):
        self.scenario = scenario
        hyb = scenario.hybrid
        tic = time.perf_counter()
        if not isinstance(scenario.vehicle, (Motorboat, Sailboat)):
            raise ScenarioError("the hybrid needs a motorboat or a sailboat", "vehicle.type", scenario.source)
        self.plant = compile_model(scenario)
        self.apf = APFGuidance(self.plant)
        if hyb.formulation == "thesis":
            if not isinstance(scenario.vehicle, Motorboat):
                raise ScenarioError('the "thesis" formulation is Listing B.8\'s motorboat', "hybrid.formulation",
                                    scenario.source)
            self.rh = ThesisRH(scenario)
        else:
            self.rh = SoundRH(scenario)
        self.build_s = time.perf_counter() - tic
        self.counters = {"updates": 0, "fallbacks": 0, "nlp_failures": 0, "over_budget": 0}
        self.update_times = []
        self.iterations = 0
        self._previous = None

    # -- one update
    def plan(self, x):
        """Solve the RH NLP from state x; returns (controls, step lengths) to apply, or None."""
        rh = self.rh
        tic = time.perf_counter()  # the whole update: intermediate goal, guess and solve
        p = rh.parameters(x)
        w0 = rh.initial_guess(x, self._previous)
        try:
            prev = self._previous
            if prev is not None and getattr(rh, "warm_duals", False):
                sol = rh.nlp.solve(p, w0, rh.shift_duals(prev.lam_w), rh.shift_duals_g(prev.lam_g), warm=True)
            else:
                sol = rh.nlp.solve(p, w0)
        except RuntimeError:
            sol = None
        elapsed = time.perf_counter() - tic
        self.update_times.append(elapsed)
        self.counters["updates"] += 1
        if sol is None or not sol.success or not np.all(np.isfinite(sol.w)):
            self.counters["nlp_failures"] += 1
            self._previous = None
            return None
        if elapsed > self.scenario.hybrid.time_budget_s:
            self.counters["over_budget"] += 1
            self._previous = None
            return None
        self.iterations += sol.iterations
        self._previous = sol
        return rh.applied_segment(sol)

    def run(self, progress=None):
        from ..simulate import _crossed, _end_on_line, initial_state
        sc, hyb, mission = self.scenario, self.scenario.hybrid, self.scenario.mission
        x = initial_state(sc)
        goal = np.asarray(sc.goal, float)
        ts, xs, us = [0.0], [x], []
        ended, t = "t_max", 0.0
        tic = time.perf_counter()
        while t < mission.t_max - 1e-9:
            seg = self.plan(x)
            if seg is None:  # APF fallback for this step
                self.counters["fallbacks"] += 1
                n = max(1, int(round(hyb.step / sc.apf.dt)))  # APF steps lasting one hybrid step
                seg_u, seg_dt = [], []
                xx = x
                for k in range(n):
                    u = self.apf(t + k * sc.apf.dt, xx)
                    seg_u.append(u)
                    seg_dt.append(sc.apf.dt)
                    xx = np.asarray(self.plant.step(xx, u, sc.apf.dt)).ravel()
                seg = (np.array(seg_u), np.array(seg_dt))
            done = False
            for u, dt in zip(*seg):
                if t >= mission.t_max - 1e-9:
                    done = True
                    break
                x_next = np.asarray(self.plant.step(x, u, dt)).ravel()
                if not np.all(np.isfinite(x_next)):
                    ended, done = "non_finite", True
                    break
                us.append(np.asarray(u, float))
                t += dt
                ts.append(t)
                xs.append(x_next)
                x = x_next
                if mission.finish == "line" and _crossed(mission, sc.start[1], sc.goal[1], x[1]):
                    _end_on_line(self.plant, ts, xs, u, sc.goal[1])
                    ended, done = "finish_line", True
                    break
                speed = float(np.linalg.norm(np.asarray(self.plant.ground_velocity(x, u)).ravel()))
                if np.linalg.norm(x[:2] - goal) <= mission.goal_tol and speed <= mission.speed_tol:
                    ended, done = "goal", True
                    break
            if progress is not None and self.counters["updates"] % 20 == 0:
                progress(t, mission.t_max)
            if done:
                break
        solve_s = time.perf_counter() - tic
        return np.array(ts), np.array(xs), np.array(us), ended, solve_s


class ThesisRH:
    """Listing B.8's NLP: free tf, delta-v per step bounded, terminal constraint at
    the APF's intermediate state (the APF rollout in a current-free planner)."""

    def __init__(self, scenario):
        from ..ocp import parabolic_part, parabolic_stream_step
        tic = time.perf_counter()
        hyb = scenario.hybrid
        self.scenario = scenario
        self.apf_planner = compile_model(scenario, knowledge_scale=0.0)  # Listing B.8: U_max = 0 in its APF
        stream = parabolic_part(scenario.current)
        if stream is None:
            raise ScenarioError('the "thesis" formulation (Listing B.8) needs a parabolic stream',
                                "hybrid.formulation", scenario.source)
        h, vrm = stream.width, hyb.knowledge_scale * stream.u_max
        x, dv, dT = ca.SX.sym("x", 4), ca.SX.sym("dv", 2), ca.SX.sym("dT")
        x_next = parabolic_stream_step(x, dv[0] / dT, dv[1] / dT, dT, h, vrm)  # Listing B.8's EOM
        step = ca.Function("listing_b8_step", [x, dv, dT], [x_next])
        m = hyb.thesis_dv_max
        self.N = hyb.nodes
        self.nlp = MultipleShooting(step, 4, 2, self.N, lbu=[-m, -m], ubu=[m, m], t_min=1e-6, t_max=30.0,
                                    terminal="fixed", solver=hyb.solver, max_iter=hyb.max_iter, tol=1e-6)
        self.build_s = time.perf_counter() - tic
        self._goal_state = None

    def _apf_rollout(self, x):
        """Listing B.8's APF(): K = 100, dv_max = thesis_dv_max, no current, H steps."""
        sc, hyb = self.scenario, self.scenario.hybrid
        apf = sc.apf
        xs = [np.asarray(x, float)]
        for _ in range(self.N):
            xk = xs[-1]
            g = np.asarray(self.apf_planner.grad_phi(xk[:2])).ravel()
            dv = -apf.gain * g - xk[2:4]
            n = np.linalg.norm(dv)
            if n > hyb.thesis_dv_max:
                dv = dv * hyb.thesis_dv_max / n
            xs.append(np.asarray(self.apf_planner.planner_step(xk, dv / apf.dt, apf.dt)).ravel())
        return np.array(xs)

    def parameters(self, x):
        roll = self._apf_rollout(x)
        self._roll = roll
        return np.concatenate([x, roll[-1]])

    def initial_guess(self, x, previous):
        roll = self._roll
        T = self.N * self.scenario.apf.dt
        controls = np.diff(roll[:, 2:4], axis=0)
        return self.nlp.pack(roll, controls, T)

    def applied_segment(self, sol):
        n = self.scenario.hybrid.applied
        dT = sol.t_f / self.N
        dv = sol.controls[:n]
        return dv / dT, np.full(len(dv), dT)  # thrust = delta-v / step length, as Listing B.8 applies it




def run_hybrid(scenario, progress=None, **options):
    """``solve(scenario, "hybrid")``."""
    from ..simulate import build_result
    if options:
        raise ScenarioError(f"unknown option(s) for method hybrid: {', '.join(sorted(options))}", source="<python>")
    law = HybridGuidance(scenario)
    t, states, controls, ended, solve_s = law.run(progress)
    control_t = list(t)
    counters = dict(law.counters)
    counters["fallback_steps"] = counters.pop("fallbacks")
    return build_result("hybrid", law.plant, t, states, controls, control_t, build_s=law.build_s,
                        solve_s=solve_s, step_times=law.update_times, iterations=law.iterations, ended=ended,
                        counters=counters, settings={"hybrid": asdict(scenario.hybrid)})
