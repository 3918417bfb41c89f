"""Baseline APF guidance, as Listings B.1 (motorboat) and B.2 (sailboat).

Each APF step of length dt [s]:

1. the commanded change of velocity, delta-v = -K grad(phi) - v  (Fig. 3.4),
   where v is the ground velocity the guidance believes in: the velocity through
   the water plus its *model* of the current (none in the thesis);
2. the control threshold: no update while v is within ``threshold_deg`` of
   -grad(phi) (the Listings' ``pot_ang``);
3. saturation: |delta-v| <= accel_max * dt when ``saturate``;
4. the control that realises delta-v: the motorboat's thrust is delta-v/dt; the
   sailboat's sail angle (and drag) come from a small bounded root solve with the
   exact Jacobian of the compiled dynamics, with the thesis's fallback (sail
   along the commanded velocity) when no solution exists.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from ..model import Model, compile_model
from ..simulate import Law, run_law
from ..vehicles import Sailboat


def apf_delta_v(model: Model, x, grad):
    """Steps 1-3 above as SX expressions of the state ``x`` and the potential's
    gradient ``grad`` at x: (dv, updated, saturated).  The one place the APF law
    is written; the simulator's law and the differentiable rollout both use it."""
    sc = model.scenario
    apf = sc.apf
    r = x[:2]
    believed_current = model.planner_current(r)
    v = x[2:4] + believed_current
    dv = -apf.gain * grad - v
    nv, ng = ca.norm_2(v), ca.norm_2(grad)
    # angle between v and -grad (Listing B.1); v = 0 gives 90 deg as there.
    cos_angle = ca.if_else(nv > 0, -ca.dot(v, grad) / (nv * ca.fmax(ng, 1e-300)), 0.0)
    angle = ca.acos(ca.fmin(1.0, ca.fmax(-1.0, cos_angle))) * 180.0 / math.pi
    # threshold_deg = 0 switches the control threshold off (always update)
    updated = ca.logic_or(ca.logic_or(angle > apf.threshold_deg, ng == 0), apf.threshold_deg == 0)
    dv = ca.if_else(updated, dv, ca.DM.zeros(2))
    saturated = ca.SX(0)
    accel_max = sc.vehicle.accel_limit
    if apf.saturate and math.isfinite(accel_max):
        limit = accel_max * apf.dt
        ndv = ca.norm_2(dv)
        saturated = ndv > limit
        dv = ca.if_else(saturated, dv * limit / ca.fmax(ndv, 1e-300), dv)
    return dv, updated, saturated


def _apf_delta_v_function(model: Model) -> ca.Function:
    """x -> (dv, updated, saturated) with the compiled potential's gradient."""
    x = ca.SX.sym("x", model.nx)
    dv, updated, saturated = apf_delta_v(model, x, model.grad_phi(x[:2]))
    return ca.Function("apf_delta_v", [x], [dv, updated, saturated], ["x"], ["dv", "updated", "saturated"])


class APFGuidance(Law):
    """``law(t, x) -> u`` for the baseline APF (see the module docstring), held for apf.dt.

    Counters: ``steps``, ``threshold_holds`` (no update), ``saturated`` (delta-v
    clipped), ``sail_solved`` / ``sail_fallback`` (sailboat root solve outcomes).
    ``commanded_position`` is where the law expected to be after the step with
    no external forces (the red triangles of Fig. 3.8).
    """

    def __init__(self, model: Model):
        self.model = model
        self.scenario = model.scenario
        self.dt = self.hold = self.scenario.apf.dt
        vehicle = self.scenario.vehicle
        if not vehicle.has_velocity_state:
            raise ScenarioError(f"the APF law needs a vehicle with a velocity state (motorboat or sailboat), "
                                f"not {vehicle.kind}", "vehicle.type", self.scenario.source)
        self.delta_v = _apf_delta_v_function(model)
        self.sail = SailInversion(model) if isinstance(vehicle, Sailboat) else None
        self.counters = {"steps": 0, "threshold_holds": 0, "saturated": 0, "stalls": 0, "oscillations": 0,
                         "escape_steps": 0}
        apf = self.scenario.apf
        self._slow_steps = 0
        self._reversals = []  # step numbers of delta-v reversals
        self._previous_dv = None
        self._oscillating = False
        self._escape_left = 0  # steps of escape perturbation still to apply
        self.goal = np.asarray(self.scenario.goal, float)
        accel_max = vehicle.accel_limit
        self.limit = accel_max * self.dt if apf.saturate and math.isfinite(accel_max) else math.inf
        self.grad = model.grad_phi
        self.believed_current = model.planner_current
        if self.sail is not None:
            self.counters.update(sail_solved=0, sail_fallback=0)
        self.iterations = 0
        self.commanded_position = None

    def _local_minimum(self, x, dv) -> bool:
        """Stall and oscillation detection (counted once per episode); True while
        the law should apply the escape perturbation."""
        apf, c = self.scenario.apf, self.counters
        k = c["steps"]
        speed = float(np.linalg.norm(x[2:4] + np.asarray(self.believed_current(x[:2])).ravel()))
        far = float(np.linalg.norm(x[:2] - self.goal)) > self.scenario.mission.goal_tol
        self._slow_steps = self._slow_steps + 1 if (speed < apf.stall_speed and far) else 0
        stalled = self._slow_steps >= apf.stall_window
        if self._slow_steps == apf.stall_window:
            c["stalls"] += 1
        if self._previous_dv is not None and float(np.dot(dv, self._previous_dv)) < 0.0:
            self._reversals.append(k)
        self._previous_dv = dv
        self._reversals = [j for j in self._reversals if k - j < apf.stall_window]
        oscillating = len(self._reversals) >= 3
        if oscillating and not self._oscillating:  # count an episode once, when it starts
            c["oscillations"] += 1
        self._oscillating = oscillating
        if (stalled or oscillating) and far:
            self._escape_left = apf.stall_window  # an escape lasts one window
        self._escape_left = max(0, self._escape_left - 1)
        return self._escape_left > 0 and far

    def __call__(self, t, x):
        dv, updated, saturated = (np.asarray(o).ravel() for o in self.delta_v(x))
        c = self.counters
        c["steps"] += 1
        c["threshold_holds"] += int(not updated[0])
        c["saturated"] += int(saturated[0])
        if self._local_minimum(x, dv) and self.scenario.apf.escape:
            g = np.asarray(self.grad(x[:2])).ravel()
            n = float(np.linalg.norm(g))
            across = np.array([g[1], -g[0]]) / n if n > 0 else np.array([1.0, 0.0])
            dv = dv + self.scenario.apf.escape_speed * across
            nd = float(np.linalg.norm(dv))
            if nd > self.limit:
                dv = dv * self.limit / nd
            c["escape_steps"] += 1
        v_new = x[2:4] + dv
        self.commanded_position = x[:2] + self.dt * v_new
        if self.sail is None:
            return dv / self.dt
        u, solved, iters = self.sail.solve(x, dv, self.dt)
        self.iterations += iters
        c["sail_solved" if solved else "sail_fallback"] += 1
        return u


    def warnings(self):
        c = self.counters
        if c.get("sail_fallback") and c["sail_fallback"] == c["steps"]:
            return [f"every sail solve fell back ({c['steps']} of {c['steps']} steps): no sail angle realised the "
                    "commanded delta-v"]
        return []


class SailInversion:
    """Find the sail angle (and drag, when ``apf.use_drag``) that realises a delta-v.

    ``apf.sail_solve = "delta_v"``: solve dt * a(theta, D_y) = delta-v, where a is
    the compiled sailboat acceleration (Eq. A.1), by projected Gauss-Newton with
    the exact CasADi Jacobian, inside the sail and drag bounds.
    ``"thesis"``: Listing B.2's equations, which equate the *new velocity*
    v + delta-v with dt * a(theta); the Listing's sail angle is not bounded.
    When no root exists, "thesis" points the sail along the commanded velocity
    v + delta-v with no drag (Listing B.2's fallback); "delta_v" uses the bounded
    least-squares solution, the achievable delta-v closest to the command (what
    the thesis's text describes).

    The Gauss-Newton iterations are unrolled into one SX Function (``ITERATIONS``
    steps), so a solve is one call and can be code-generated with the rest.
    """

    TOL = 1e-8
    ITERATIONS = 12
    STARTS = 7  # circle inverses (up to 4 drags), the fallback, the previous solution, mid-range

    def __init__(self, model: Model):
        sc = model.scenario
        self.mode = sc.apf.sail_solve
        self.use_drag = bool(sc.apf.use_drag and sc.vehicle.drag_max > 0)
        lo, hi = model.control_bounds()
        lo, hi = list(lo), list(hi)
        if self.mode == "thesis":
            lo[0], hi[0] = -math.inf, math.inf
        if not self.use_drag:
            lo[1] = hi[1] = 0.0
        self.lo, self.hi = np.array(lo, float), np.array(hi, float)
        self.fn = self._newton_function(model)
        self.fn_many = self.fn.map(self.STARTS)
        self.relaxation = sc.vehicle.relaxation(sc.wind)
        self.previous = None

    def _newton_function(self, model):
        x = ca.SX.sym("x", model.nx)
        target = ca.SX.sym("target", 2)
        dt = ca.SX.sym("dt")
        u0 = ca.SX.sym("u0", model.nu)
        u_sym = ca.SX.sym("u", model.nu)
        res_expr = dt * model.dynamics(x, u_sym)[2:4] - target
        free = [0, 1] if self.use_drag else [0]
        jac_expr = ca.jacobian(res_expr, u_sym[free])
        res_fn = ca.Function("res", [x, u_sym, target, dt], [res_expr, jac_expr])
        u = u0
        for _ in range(self.ITERATIONS):
            res, J = res_fn(x, u, target, dt)
            JT = J.T
            step = -ca.solve(ca.mtimes(JT, J) + 1e-12 * ca.SX.eye(len(free)), ca.mtimes(JT, res))
            parts = [u[i] for i in range(model.nu)]
            for j, i in enumerate(free):
                parts[i] = ca.fmin(ca.fmax(u[i] + step[j], self.lo[i]), self.hi[i])
            u = ca.vertcat(*parts)
        res, _ = res_fn(x, u, target, dt)
        return ca.Function("sail_gauss_newton", [x, target, dt, u0], [u, ca.norm_2(res)],
                           ["x", "target", "dt", "u0"], ["u", "residual"])

    def _drags_on_circle(self, accel):
        """Drags D in [0, drag_max] that put the push p = a + (0, D) on the wind's
        push circle |p - c| = W/2, i.e. |p|^2 = W p.(cos beta, sin beta): the roots
        of a quadratic in D (just D = 0 without drag)."""
        if not self.use_drag:
            return [0.0]
        c = np.asarray(self.relaxation.center)
        ax, ay = accel
        # |p - c|^2 - r^2 = D^2 + 2 D (ay - cy) + (ax - cx)^2 + (ay - cy)^2 - r^2
        b = 2.0 * (ay - c[1])
        q = (ax - c[0]) ** 2 + (ay - c[1]) ** 2 - self.relaxation.radius ** 2
        disc = b * b - 4.0 * q
        out = [0.0, 0.5 * self.hi[1]]
        if disc >= 0:
            for root in ((-b - math.sqrt(disc)) / 2.0, (-b + math.sqrt(disc)) / 2.0):
                if 0.0 <= root <= self.hi[1]:
                    out.append(root)
        return out

    def solve(self, x, dv, dt):
        """(u, solved, iterations) for the commanded delta-v ``dv`` from state ``x``."""
        v_new = x[2:4] + dv
        target = v_new if self.mode == "thesis" else dv
        fallback = np.array([_wrap_into(math.atan2(v_new[1], v_new[0]), self.lo[0], self.hi[0]), 0.0])
        starts = [fallback] + ([self.previous] if self.previous is not None else [])
        if self.relaxation is not None:
            # the exact inverse where the push is reachable: the push circle's polar angle
            accel = np.asarray(target, float) / dt
            drags = self._drags_on_circle(accel)
            rows = [[accel[0], accel[1] + drag, drag] for drag in drags]
            angles = self.relaxation.to_controls(rows)[:, 0]  # all inverses in one call
            starts[:0] = [np.array([angle, drag]) for angle, drag in zip(angles[::-1], drags[::-1])]
        starts.append(0.5 * (np.where(np.isfinite(self.lo), self.lo, 0) + np.where(np.isfinite(self.hi),
                                                                                   self.hi, 0)))
        tol = self.TOL * (1.0 + float(np.linalg.norm(target)))
        # all starts in one call of the mapped solver (padded to a fixed count)
        starts = starts[:self.STARTS] + [starts[-1]] * (self.STARTS - len(starts[:self.STARTS]))
        U0 = np.clip(np.array(starts), self.lo, self.hi).T
        U, R = self.fn_many(x, target, dt, U0)
        U, R = np.asarray(U), np.asarray(R).ravel()
        solved = np.nonzero(R < tol)[0]
        if solved.size:
            u = U[:, solved[0]].copy()
            self.previous = u
            return u, True, self.STARTS * self.ITERATIONS
        # No root: Listing B.2 sails along the commanded velocity; the sound mode
        # takes the achievable delta-v closest to the command (the thesis's text).
        chosen = fallback if self.mode == "thesis" else U[:, int(np.argmin(R))].copy()
        self.previous = chosen
        return chosen, False, self.STARTS * self.ITERATIONS


def _wrap_into(angle, lo, hi):
    """The angle (mod 2 pi) closest to the interval [lo, hi], clipped into it."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return angle
    mid = 0.5 * (lo + hi)
    angle = mid + math.remainder(angle - mid, 2 * math.pi)
    return min(max(angle, lo), hi)


def run_apf(scenario, progress=None, **options):
    """``solve(scenario, "apf")``: the baseline APF in closed loop; a :class:`~apf_ocp.results.Result`."""
    if options:
        raise ScenarioError(f"unknown option(s) for method apf: {', '.join(sorted(options))}", source="<python>")
    tic = time.perf_counter()
    model = compile_model(scenario)
    law = APFGuidance(model)
    settings = {"apf": {**asdict(scenario.apf), "knowledge_scale": scenario.apf.knowledge_scale}}
    return run_law("apf", model, law, time.perf_counter() - tic, progress, settings)
