"""Fields's continuous-control law (Section 3.5, Eq. 3.11-3.14), from the compiled model.

The desired acceleration over ground is

    r'' = -H(phi) r' - K_d (grad phi + r')                       (Eq. 3.13)

with H the exact Hessian of the potential (CasADi AD).  Then the velocity
potential phi_v = 1/2 |-grad phi - r'|^2 (Eq. 3.11) obeys
d(phi_v)/dt = -2 K_d phi_v (Eq. 3.14 with K_d = k_d I): r' converges to
-grad phi exponentially, and r to the potential's minimum.

For a motorboat r' = v + U(r), so r'' = a + J_U(r) r': the thrust is
a = r''_desired - J_U(r) r', which compensates the current's own time
derivative along the path (what Listing B.3's ``cont_contr`` computes by
hand, here exact from the compiled current's Jacobian).  The law needs a
fully actuated vehicle (direct control of acceleration).
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, replace

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from ..model.model import Model, compile_model
from ..sim.simulate import Law, run_law
from ..world.vehicles import Motorboat


def control_model(scenario) -> Model:
    """The model whose potential the law follows: the scenario's obstacles with a
    quadratic attractive term of matrix ``continuous.Q``, and the law's knowledge
    of the current."""
    cont = scenario.continuous
    cache = scenario.__dict__.setdefault("_control_models", {})  # one shaped scenario per (Q, knowledge)
    key = (cont.Q, cont.knowledge_scale)
    if key not in cache:
        cache[key] = scenario.replace(apf=replace(scenario.apf, attractive="quadratic", Q=cont.Q))
    return compile_model(cache[key], knowledge_scale=cont.knowledge_scale)


def continuous_control_function(model: Model, kd: float, accel_max: float = math.inf) -> ca.Function:
    """(x, t) -> (a, phi_v): the thrust of Eq. 3.13 with current compensation, and the
    velocity potential of Eq. 3.11 (as the law believes it).

    The ground acceleration is the thrust plus the current's rate of change along
    the path, dU/dt = J_U r' + dU/dt|_r (the last term when the current changes in
    time), so the thrust that realises Eq. 3.13's r'' is r'' - J_U r' - dU/dt|_r."""
    x, t = ca.SX.sym("x", model.nx), ca.SX.sym("t")
    r = x[:2]
    rdot = x[2:4] + model.planner_current(r, t)
    grad = model.grad_phi(r)
    H = model.hess_phi(r)
    rddot = -ca.mtimes(H, rdot) - kd * (grad + rdot)  # Eq. 3.13
    J = ca.jacobian(model.planner_current(r, t), r)
    a = rddot - ca.mtimes(J, rdot)
    if not model.steady:
        a = a - model.planner_current_rate(r, t)
    if math.isfinite(accel_max):
        na = ca.norm_2(a)
        a = ca.if_else(na > accel_max, a * accel_max / ca.fmax(na, 1e-300), a)
    e = -grad - rdot
    return ca.Function("continuous_control", [x, t], [a, 0.5 * ca.dot(e, e)], ["x", "t"], ["accel", "phi_v"])


class ContinuousGuidance(Law):
    """``law(t, x) -> u`` for Eq. 3.13, held for continuous.dt; records phi_v at
    every update (``phi_v``)."""

    def __init__(self, scenario, function: ca.Function | None = None):
        if not isinstance(scenario.vehicle, Motorboat):
            raise ScenarioError("continuous control needs a fully actuated vehicle (motorboat), not "
                                f"{scenario.vehicle.kind}", "vehicle.type", scenario.source)
        cont = scenario.continuous
        self.hold = cont.dt
        self.model = control_model(scenario)
        limit = scenario.vehicle.accel_max if cont.saturate else math.inf
        self.fn = function if function is not None else continuous_control_function(self.model, cont.kd, limit)
        self.phi_v = []
        self.counters = {"steps": 0, "saturated": 0}
        self.limit = limit

    def __call__(self, t, x):
        a, phi_v = self.fn(x, t)
        a = np.asarray(a).ravel()
        self.phi_v.append(float(phi_v))
        self.counters["steps"] += 1
        if math.isfinite(self.limit) and np.linalg.norm(a) >= self.limit * (1 - 1e-12):
            self.counters["saturated"] += 1
        return a

    def extras(self, n_controls):
        return {"phi_v": self.phi_v[:n_controls]}


def run_continuous(scenario, progress=None, functions=None, **options):
    """``solve(scenario, "continuous")``; ``functions`` may hold ``continuous_control``."""
    if options:
        raise ScenarioError(f"unknown option(s) for method continuous: {', '.join(sorted(options))}",
                            source="<python>")
    tic = time.perf_counter()
    plant = compile_model(scenario)
    law = ContinuousGuidance(scenario, (functions or {}).get("continuous_control"))
    return run_law("continuous", plant, law, time.perf_counter() - tic, progress,
                   {"continuous": asdict(scenario.continuous)})
