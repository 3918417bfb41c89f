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
from ..model.model import Model, compile_model
from ..sim.simulate import Law, run_law
from ..world.vehicles import Sailboat


def apf_delta_v(model: Model, x, grad, t=0.0):
    """Steps 1-3 above as SX expressions of the state ``x`` at time ``t`` [s] and the
    potential's gradient ``grad`` at x: (dv, updated, saturated).  The one place the APF law
    is written; the simulator's law and the differentiable rollout both use it."""
    sc = model.scenario
    apf = sc.apf
    r = x[:2]
    believed_current = model.planner_current(r, t)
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


#: the APF law's memory between steps (a vector, so the law is one Function that
#: C code can call): the step count, the stall and oscillation detectors, the
#: escape still to apply, and the sail solve's previous solution
MEMORY = ("step", "slow_steps", "reversal_1", "reversal_2", "reversal_3", "previous_dv_x", "previous_dv_y",
          "has_previous_dv", "oscillating", "escape_left", "previous_sail_angle", "previous_drag",
          "has_previous_sail")
#: what the law reports about each step (1 or 0), in this order
FLAGS = ("updated", "saturated", "stall_started", "oscillation_started", "escape", "sail_solved", "sail_fallback")
_NO_REVERSAL = -1e30  # a reversal "long ago": outside every window


def initial_memory() -> np.ndarray:
    """The APF law's memory before its first step."""
    m = np.zeros(len(MEMORY))
    m[[MEMORY.index(f"reversal_{i}") for i in (1, 2, 3)]] = _NO_REVERSAL
    return m


def apf_law_function(model: Model, sail: "SailInversion | None" = None) -> ca.Function:
    """The whole APF step as one SX Function (the Python law and generated C call it):

    ``apf_law(x, memory, t) -> (u, memory_next, flags, commanded_position)``

    (t [s] the absolute time, for the planner's current and the wind when they change in time)

    delta-v (:func:`apf_delta_v`), the stall and oscillation detection (each
    episode flagged once, when it starts), the escape perturbation when
    ``apf.escape``, and the control that realises delta-v: thrust dv/dt, or the
    sail solve of ``sail``.  ``memory`` is laid out as ``MEMORY``, ``flags`` as ``FLAGS``.
    """
    sc = model.scenario
    apf = sc.apf
    x = ca.SX.sym("x", model.nx)
    mem = ca.SX.sym("memory", len(MEMORY))
    t = ca.SX.sym("t")
    m = {name: mem[i] for i, name in enumerate(MEMORY)}
    grad = model.grad_phi(x[:2])
    dv, updated, saturated = apf_delta_v(model, x, grad, t)
    accel_max = sc.vehicle.accel_limit
    limit = accel_max * apf.dt if apf.saturate and math.isfinite(accel_max) else math.inf
    window = apf.stall_window
    k = m["step"] + 1
    # stall: stall_window steps in a row slow and away from the goal
    speed = ca.norm_2(x[2:4] + model.planner_current(x[:2], t))
    far = ca.norm_2(x[:2] - ca.DM(sc.goal)) > sc.mission.goal_tol
    slow = ca.if_else(ca.logic_and(speed < apf.stall_speed, far), m["slow_steps"] + 1, 0)
    stalled = slow >= window
    stall_started = slow == window
    # oscillation: three reversals of delta-v within the window (the three latest suffice)
    reversed_ = ca.logic_and(m["has_previous_dv"], ca.dot(dv, ca.vertcat(m["previous_dv_x"], m["previous_dv_y"])) < 0)
    r1 = ca.if_else(reversed_, k, m["reversal_1"])
    r2 = ca.if_else(reversed_, m["reversal_1"], m["reversal_2"])
    r3 = ca.if_else(reversed_, m["reversal_2"], m["reversal_3"])
    oscillating = k - r3 < window
    oscillation_started = ca.logic_and(oscillating, ca.logic_not(m["oscillating"]))
    escape_left = ca.if_else(ca.logic_and(ca.logic_or(stalled, oscillating), far), window, m["escape_left"])
    escape_left = ca.fmax(0, escape_left - 1)
    escape = ca.logic_and(escape_left > 0, far) if apf.escape else ca.SX(0)
    ng = ca.norm_2(grad)
    across = ca.if_else(ng > 0, ca.vertcat(grad[1], -grad[0]) / ca.fmax(ng, 1e-300), ca.DM([1.0, 0.0]))
    pushed = dv + apf.escape_speed * across
    if math.isfinite(limit):
        npd = ca.norm_2(pushed)
        pushed = ca.if_else(npd > limit, pushed * limit / ca.fmax(npd, 1e-300), pushed)
    dv_applied = ca.if_else(escape, pushed, dv)
    commanded = x[:2] + apf.dt * (x[2:4] + dv_applied)
    sail_mem = ca.vertcat(m["previous_sail_angle"], m["previous_drag"], m["has_previous_sail"])
    if sail is None:
        u, solved, fallback = dv_applied / apf.dt, ca.SX(0), ca.SX(0)
    else:
        u, ok = sail.function(x, dv_applied, apf.dt, sail_mem[:2], sail_mem[2], t)
        solved, fallback = ok, 1 - ok
        sail_mem = ca.vertcat(u, 1)
    memory_next = ca.vertcat(k, slow, r1, r2, r3, dv, 1, oscillating, escape_left, sail_mem)
    flags = ca.vertcat(updated, saturated, stall_started, oscillation_started, escape, solved, fallback)
    return ca.Function("apf_law", [x, mem, t], [u, memory_next, flags, commanded],
                       ["x", "memory", "t"], ["u", "memory_next", "flags", "commanded_position"])


class APFGuidance(Law):
    """``law(t, x) -> u`` for the baseline APF (see the module docstring), held for apf.dt:
    one call of :func:`apf_law_function` per step, its memory kept here.

    Counters: ``steps``, ``threshold_holds`` (no update), ``saturated`` (delta-v
    clipped), ``stalls`` and ``oscillations`` (episodes), ``escape_steps``,
    ``sail_solved`` / ``sail_fallback`` (sailboat root solve outcomes).
    ``commanded_position`` is where the law expected to be after the step with
    no external forces (the red triangles of Fig. 3.8).
    """

    def __init__(self, model: Model, function: ca.Function | None = None):
        self.model = model
        self.scenario = model.scenario
        self.dt = self.hold = self.scenario.apf.dt
        vehicle = self.scenario.vehicle
        if not vehicle.has_velocity_state:
            raise ScenarioError(f"the APF law needs a vehicle with a velocity state (motorboat or sailboat), "
                                f"not {vehicle.kind}", "vehicle.type", self.scenario.source)
        self.sail = SailInversion(model) if isinstance(vehicle, Sailboat) else None
        self.function = function if function is not None else apf_law_function(model, self.sail)
        self.memory = initial_memory()
        self.counters = {"steps": 0, "threshold_holds": 0, "saturated": 0, "stalls": 0, "oscillations": 0,
                         "escape_steps": 0}
        if self.sail is not None:
            self.counters.update(sail_solved=0, sail_fallback=0)
        self.iterations = 0
        self.commanded_position = None

    def __call__(self, t, x):
        u, memory, flags, commanded = self.function(x, self.memory, t)
        self.memory = np.asarray(memory).ravel()
        f = dict(zip(FLAGS, (bool(v) for v in np.asarray(flags).ravel())))
        c = self.counters
        c["steps"] += 1
        c["threshold_holds"] += int(not f["updated"])
        c["saturated"] += int(f["saturated"])
        c["stalls"] += int(f["stall_started"])
        c["oscillations"] += int(f["oscillation_started"])
        c["escape_steps"] += int(f["escape"])
        self.commanded_position = np.asarray(commanded).ravel()
        if self.sail is not None:
            self.iterations += SailInversion.STARTS * SailInversion.ITERATIONS
            c["sail_solved" if f["sail_solved"] else "sail_fallback"] += 1
        return np.asarray(u).ravel()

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

    The whole solve is one SX Function, ``function``: the Gauss-Newton iterations
    unrolled (``ITERATIONS`` steps) from ``STARTS`` starts in this order, the
    first that solves winning: the exact inverses on the wind's push circle (up
    to four drags), the fallback, the previous solution, the middle of the range.
    """

    TOL = 1e-8
    ITERATIONS = 12
    STARTS = 7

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
        self.relaxation = sc.vehicle.relaxation(sc.wind)
        self.newton = self._newton_function(model)
        self.function = self._solve_function(model)
        self.previous = None

    def _newton_function(self, model):
        x = ca.SX.sym("x", model.nx)
        target = ca.SX.sym("target", 2)
        dt = ca.SX.sym("dt")
        u0 = ca.SX.sym("u0", model.nu)
        u_sym, t = ca.SX.sym("u", model.nu), ca.SX.sym("t")
        res_expr = dt * model.dynamics(x, u_sym, t)[2:4] - target
        free = [0, 1] if self.use_drag else [0]
        jac_expr = ca.jacobian(res_expr, u_sym[free])
        res_fn = ca.Function("res", [x, u_sym, target, dt, t], [res_expr, jac_expr])
        u = u0
        for _ in range(self.ITERATIONS):
            res, J = res_fn(x, u, target, dt, t)
            JT = J.T
            step = -ca.solve(ca.mtimes(JT, J) + 1e-12 * ca.SX.eye(len(free)), ca.mtimes(JT, res))
            parts = [u[i] for i in range(model.nu)]
            for j, i in enumerate(free):
                parts[i] = ca.fmin(ca.fmax(u[i] + step[j], self.lo[i]), self.hi[i])
            u = ca.vertcat(*parts)
        res, _ = res_fn(x, u, target, dt, t)
        return ca.Function("sail_gauss_newton", [x, target, dt, u0, t], [u, ca.norm_2(res)],
                           ["x", "target", "dt", "u0", "t"], ["u", "residual"])

    def _starts(self, v_new, target, dt, previous, has_previous):
        """The STARTS starts, each (u, valid): an invalid one is never chosen."""
        lo, hi = self.lo, self.hi
        heading = ca.atan2(v_new[1], v_new[0])
        if math.isfinite(lo[0]) and math.isfinite(hi[0]):  # the angle mod 2 pi closest to the range
            mid = 0.5 * (lo[0] + hi[0])
            heading = ca.fmin(ca.fmax(mid + ca.remainder(heading - mid, 2 * math.pi), lo[0]), hi[0])
        fallback = ca.vertcat(heading, 0.0)
        middle = ca.DM(0.5 * (np.where(np.isfinite(lo), lo, 0) + np.where(np.isfinite(hi), hi, 0)))
        circle = []  # (drag, valid), in the order tried: the roots, half the drag range, none
        if self.relaxation is not None:
            if self.use_drag:
                # drags D that put the push a + (0, D) on the push circle |p - c| = W/2: a quadratic in D
                c, radius = self.relaxation.center, self.relaxation.radius
                accel = target / dt
                b = 2.0 * (accel[1] - c[1])
                q = (accel[0] - c[0]) ** 2 + (accel[1] - c[1]) ** 2 - radius ** 2
                disc = b * b - 4.0 * q
                root_disc = ca.sqrt(ca.fmax(disc, 0))
                for root in ((-b + root_disc) / 2.0, (-b - root_disc) / 2.0):
                    circle.append((root, ca.logic_and(disc >= 0, ca.logic_and(root >= 0, root <= hi[1]))))
                circle.append((ca.SX(0.5 * hi[1]), ca.SX(1)))
            circle.append((ca.SX(0.0), ca.SX(1)))
        starts = []
        for drag, valid in circle:
            accel = target / dt
            angle = self.relaxation.control_map(ca.vertcat(accel[0], accel[1] + drag, drag))[0]
            starts.append((ca.vertcat(angle, drag), valid))
        starts += [(fallback, ca.SX(1)), (previous, has_previous), (middle, ca.SX(1))]
        starts += [(middle, ca.SX(0))] * (self.STARTS - len(starts))
        return starts, fallback

    def _solve_function(self, model) -> ca.Function:
        x, dv, dt = ca.SX.sym("x", model.nx), ca.SX.sym("dv", 2), ca.SX.sym("dt")
        previous, has_previous = ca.SX.sym("previous", model.nu), ca.SX.sym("has_previous")
        t = ca.SX.sym("t")
        v_new = x[2:4] + dv
        target = v_new if self.mode == "thesis" else dv
        starts, fallback = self._starts(v_new, target, dt, previous, has_previous)
        lo, hi = ca.DM(self.lo), ca.DM(self.hi)
        U0 = ca.horzcat(*[ca.fmin(ca.fmax(u, lo), hi) for u, _ in starts])
        U, R = self.newton.map(self.STARTS)(x, target, dt, U0, t)
        valid = [v for _, v in starts]
        tol = self.TOL * (1.0 + ca.norm_2(target))
        solved = [ca.logic_and(v, R[i] < tol) for i, v in enumerate(valid)]
        first = U[:, -1]
        for i in reversed(range(self.STARTS)):  # the first start that solves
            first = ca.if_else(solved[i], U[:, i], first)
        any_solved = solved[0]
        for flag in solved[1:]:
            any_solved = ca.logic_or(any_solved, flag)
        if self.mode == "thesis":
            closest = fallback  # Listing B.2: sail along the commanded velocity
        else:  # the achievable delta-v closest to the command (the first on ties)
            closest, best = U[:, 0], ca.if_else(valid[0], R[0], ca.inf)
            for i in range(1, self.STARTS):
                better = ca.logic_and(valid[i], R[i] < best)
                closest, best = ca.if_else(better, U[:, i], closest), ca.if_else(better, R[i], best)
        u = ca.if_else(any_solved, first, closest)
        return ca.Function("sail_solve", [x, dv, dt, previous, has_previous, t], [u, any_solved],
                           ["x", "dv", "dt", "previous", "has_previous", "t"], ["u", "solved"])

    def solve(self, x, dv, dt, t=0.0):
        """(u, solved, iterations) for the commanded delta-v ``dv`` from state ``x``
        (the previous solution, kept here, is one of the starts)."""
        has = self.previous is not None
        previous = self.previous if has else np.zeros(2)
        u, solved = self.function(x, dv, dt, previous, float(has), t)
        u = np.asarray(u).ravel()
        self.previous = u
        return u, bool(int(solved)), self.STARTS * self.ITERATIONS


def run_apf(scenario, progress=None, functions=None, **options):
    """``solve(scenario, "apf")``: the baseline APF in closed loop; a :class:`~apf_ocp.sim.results.Result`.
    ``functions`` may hold the law's Function ``apf_law`` (e.g. generated C)."""
    if options:
        raise ScenarioError(f"unknown option(s) for method apf: {', '.join(sorted(options))}", source="<python>")
    tic = time.perf_counter()
    model = compile_model(scenario)
    law = APFGuidance(model, function=(functions or {}).get("apf_law"))
    settings = {"apf": {**asdict(scenario.apf), "knowledge_scale": scenario.apf.knowledge_scale}}
    return run_law("apf", model, law, time.perf_counter() - tic, progress, settings)
