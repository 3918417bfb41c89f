"""Pseudo-obstacle fitting (Section 3.4, Table 3.5) through a differentiable APF rollout.

The thesis placed n pseudo-obstacles (ellipse repulsions, Listing B.1) so that
the APF trajectory matches the OCP trajectory, by optimising their radii and x
(fixed y) or radii, x and y (free y); each of its runs took over 300 s.  Here
the whole closed-loop rollout, APF law and plant, is one CasADi graph
(``mapaccum`` over a step Function), so the matching cost has exact derivatives
through every step.  The cost is a sum of squares, and the fit is a projected
Levenberg-Marquardt on the rollout's exact Jacobian that accepts only feasible
steps which lower it (:func:`fit_pseudo_obstacles`): it never returns worse than
its start and stops by a documented rule (``CONVERGED``), not at the iteration cap.

Matching cost: sum over rollout steps of w_k (x_k - x_ref(y_k))^2, where x_ref is
the OCP path as x(y) and w_k a smooth cut-off at the far bank (the run ends
there); plus a terminal term that asks the crossing to be at the goal's x (the
thesis "constrained the APF trajectory to finish at the goal").
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from ..guidance.apf import apf_delta_v, run_apf
from ..model.model import compile_model
from ..world.potentials import EllipseRepulsive, ellipse_repulsion
from ..sim.simulate import initial_state
from ..world.vehicles import Motorboat, Sailboat


@dataclass
class FitResult:
    obstacles: list          # [(radius, x, y), ...] [m]
    cost: float              # the matching cost of the fit returned [m^2]
    initial_cost: float      # ... of its (feasible) start [m^2]; cost <= initial_cost
    success: bool            # a rule of CONVERGED stopped it
    iterations: int          # accepted LM steps
    build_s: float
    solve_s: float
    free_y: bool
    status: str = ""         # the method
    stop: str = ""           # the stopping rule that fired: one of CONVERGED, or "iteration_cap"

    def to_dict(self):
        return {"obstacles": [list(map(float, o)) for o in self.obstacles], "cost": self.cost,
                "initial_cost": self.initial_cost, "success": self.success, "iterations": self.iterations,
                "build_s": self.build_s, "solve_s": self.solve_s, "free_y": self.free_y, "status": self.status,
                "stop": self.stop}


def _law(scenario, model, x, params, n, mu):
    """The APF control as an SX expression of the state and the obstacle
    parameters (radius, x, y per obstacle): Listing B.1 for the motorboat,
    Listing B.2 (sail along the commanded velocity) for the sailboat."""
    apf = scenario.apf
    r = x[:2]
    goal = ca.DM(scenario.goal)
    phi = scenario.potential().value(r, goal)
    for i in range(n):
        radius, xc, yc = params[3 * i], params[3 * i + 1], params[3 * i + 2]
        phi = phi + ellipse_repulsion(r, goal, (xc, yc), radius, mu, apf.Q)
    grad = ca.gradient(phi, r)
    dv = apf_delta_v(model, x, grad)[0]  # the APF law itself: threshold and saturation included
    if isinstance(scenario.vehicle, Motorboat):
        return dv / apf.dt
    v_new = x[2:4] + dv
    return ca.vertcat(ca.atan2(v_new[1], v_new[0]), 0)


def rollout_function(scenario, n: int, steps: int, mu: float = 0.2) -> ca.Function:
    """(x0, params) -> states (nx x steps+1): the closed-loop APF rollout."""
    vehicle = scenario.vehicle
    if isinstance(vehicle, Sailboat) and scenario.apf.sail_solve != "thesis":
        raise ScenarioError('pseudo-obstacle fitting differentiates the Listing B.2 sail rule: use '
                            'apf.sail_solve = "thesis"', "apf.sail_solve", scenario.source)
    if not isinstance(vehicle, (Motorboat, Sailboat)):
        raise ScenarioError("pseudo-obstacle fitting needs a motorboat or sailboat", "vehicle.type",
                            scenario.source)
    model = compile_model(scenario)
    if not model.steady:
        raise ScenarioError("pseudo-obstacle fitting differentiates a rollout in a steady field; this one changes "
                            "in time", "stream", scenario.source)
    x = ca.SX.sym("x", model.nx)
    p = ca.SX.sym("p", 3 * n)
    u = _law(scenario, model, x, p, n, mu)
    step = ca.Function("apf_closed_loop_step", [x, p], [model.step(x, u, scenario.apf.dt, 0.0)])
    x0 = ca.MX.sym("x0", model.nx)
    pm = ca.MX.sym("p", 3 * n)
    roll = step.mapaccum("rollout", steps)
    X = roll(x0, ca.repmat(pm, 1, steps))
    return ca.Function("apf_rollout", [x0, pm], [ca.horzcat(x0, X)], ["x0", "p"], ["X"])


#: the fit's stopping rules (:func:`fit_pseudo_obstacles`), first to hold wins (FitResult.stop):
#: "cost_decrease": the last WINDOW iterations lowered the LM objective by less than FTOL
#: (relative); "step": an accepted step moved every variable by less than XTOL (relative, or
#: absolute below 1); "no_descent": no step lowers it even at damping LAMBDA_MAX (a local
#: minimum to the precision of the rollout).  Otherwise the fit ends at max_iter
#: ("iteration_cap", not converged).
FTOL = 1e-3
WINDOW = 20
XTOL = 1e-9
LAMBDA_MAX = 1e10
CONVERGED = ("cost_decrease", "step", "no_descent")
#: weight [m^2] of the barrier that keeps the LM steps off the obstacles' walls: the residual
#: sqrt(BARRIER) log((g + 0.05) / g) per step and obstacle, g = d - 1.05 >= 0 the clearance
BARRIER = 1.0


@dataclass
class FitNLP:
    """The fit as an NLP in z (per obstacle: radius [m], x [m], and y [m] when free):
    ``cost`` the matching cost [m^2], ``g`` >= 0 the path outside every obstacle."""
    z: object
    residuals: object        # cost = sum(residuals^2) [m^2]
    cost: object
    g: object
    z0: np.ndarray
    lbz: np.ndarray
    ubz: np.ndarray
    ys: np.ndarray           # the fixed y of each obstacle (the start's y when free) [m]
    free_y: bool

    def obstacles(self, z) -> list:
        z, n = np.asarray(z, float).ravel(), len(self.ys)
        if self.free_y:
            return [(z[3 * i], z[3 * i + 1], z[3 * i + 2]) for i in range(n)]
        return [(z[2 * i], z[2 * i + 1], self.ys[i]) for i in range(n)]


def fit_nlp(scenario, reference_x, reference_y, n: int = 3, free_y: bool = False, mu: float = 0.2,
            radius0: float = 10.0, x_init: float | None = None, steps: int | None = None) -> FitNLP:
    """The matching cost, constraints, bounds and start of :func:`fit_pseudo_obstacles`."""
    ry = np.asarray(reference_y, float)
    rx = np.asarray(reference_x, float)
    order = np.argsort(ry)
    ry, rx = ry[order], rx[order]
    keep = np.concatenate([[True], np.diff(ry) > 1e-9])
    x_ref = ca.interpolant("x_ref", "linear", [ry[keep]], rx[keep])
    h = scenario.goal[1]
    if steps is None:
        steps = int(math.ceil(1.5 * _nominal_time(scenario) / scenario.apf.dt))
    roll = rollout_function(scenario, n, steps, mu)
    ys = np.linspace(scenario.start[1], h, n) if n > 1 else np.array([0.5 * (scenario.start[1] + h)])
    xi = 0.5 * (scenario.start[0] + scenario.goal[0]) if x_init is None else x_init
    z = ca.MX.sym("z", 2 * n if not free_y else 3 * n)
    parts = []
    for i in range(n):
        if free_y:
            parts += [z[3 * i], z[3 * i + 1], z[3 * i + 2]]
        else:
            parts += [z[2 * i], z[2 * i + 1], float(ys[i])]
    params = ca.vertcat(*parts)
    X = roll(ca.DM(initial_state(scenario)), params)
    xs, yk = X[0, :], X[1, :]
    w = 0.5 * (1 + ca.tanh((h - yk) / 2.0))             # 1 before the far bank, 0 after
    bump = w * (1 - w)                                   # peaks where the path crosses it
    err = xs - x_ref(ca.fmin(ca.fmax(yk, ry[0]), ry[-1]).T).T
    # the cost is sum(residuals^2): sum_k w_k err_k^2 + 10 sum_k bump_k (x_k - x_B)^2
    # (the weights floored at 1e-300: sqrt has no derivative at 0, where tanh saturates)
    residuals = ca.horzcat(ca.sqrt(ca.fmax(w, 1e-300)) * err,
                           ca.sqrt(10.0 * ca.fmax(bump, 1e-300)) * (xs - scenario.goal[0])).T
    cost = ca.sumsqr(residuals)
    g = []
    for i in range(n):  # the path stays outside each ellipse (d >= 1.05) at every step
        d = ((xs - params[3 * i + 1]) ** 2 + (yk - params[3 * i + 2]) ** 2) / params[3 * i] ** 2
        g.append((d - 1.05).T)
    per = [radius0, xi] if not free_y else [radius0, xi, 0.0]
    z0 = np.ravel([per[:2] + ([y] if free_y else []) for y in ys])
    lbz = np.ravel([[1.0, -1e3] + ([-0.25 * h] if free_y else []) for _ in ys])
    ubz = np.ravel([[50.0, 1e3] + ([1.25 * h] if free_y else []) for _ in ys])
    return FitNLP(z, residuals, cost, ca.vertcat(*g), z0, lbz, ubz, ys, free_y)


def feasible_start(nlp: FitNLP, shrink: float = 0.8, tries: int = 40) -> np.ndarray:
    """The start with each obstacle that the path enters shrunk (radius times ``shrink``,
    at least 1 m) until the path clears every obstacle: the fit starts feasible, so
    its start cost is that of a valid fit."""
    clearance = ca.Function("clearance", [nlp.z], [nlp.g])
    m, n = (3 if nlp.free_y else 2), len(nlp.ys)
    z = nlp.z0.copy()
    for _ in range(tries):
        g = np.asarray(clearance(z)).reshape(n, -1)
        inside = g.min(axis=1) < 0
        if not inside.any():
            break
        z[0::m][inside] = np.maximum(1.0, z[0::m][inside] * shrink)
    return z


def _lm_functions(nlp: FitNLP):
    """CasADi Functions of the LM loop, r the matching residuals and the barrier's:
    value(z) -> (sum r^2, min clearance, matching cost [m^2]) and step(z, lambda) -> dz,
    the damped Gauss-Newton step (J'J + lambda D) dz = -J'r, D = diag(J'J) (Marquardt,
    floored at 1e-6 of its largest entry), over the variables not held on a bound."""
    z = nlp.z
    r = ca.vertcat(nlp.residuals, math.sqrt(BARRIER) * ca.log((nlp.g + 0.05) / ca.fmax(nlp.g, 1e-300)))
    J = ca.jacobian(r, z)
    A, grad = ca.mtimes(J.T, J), ca.mtimes(J.T, r)
    lam = ca.MX.sym("lambda")
    # a variable on a bound that the gradient pushes outwards stays there (projected LM)
    lo, hi = ca.DM(nlp.lbz), ca.DM(nlp.ubz)
    free = 1 - ca.logic_or(ca.logic_and(z <= lo, grad > 0), ca.logic_and(z >= hi, grad < 0))
    M = ca.diag(free)
    Am, gm = ca.mtimes([M, A, M]), free * grad
    d = ca.diag(Am)
    D = ca.diag(ca.fmax(d, 1e-6 * ca.mmax(d) + 1e-300))
    dz = -ca.solve(Am + lam * D + ca.diag(1 - free), gm)
    value = ca.Function("fit_value", [z], [ca.sumsqr(r), ca.mmin(nlp.g), nlp.cost])
    step = ca.Function("fit_step", [z, lam], [dz])
    return value, step


def fit_pseudo_obstacles(scenario, reference_x, reference_y, n: int = 3, free_y: bool = False,
                         mu: float = 0.2, radius0: float = 10.0, x_init: float | None = None,
                         steps: int | None = None, max_iter: int = 500) -> FitResult:
    """Place ``n`` pseudo-obstacles so the scenario's APF path matches the reference
    path (x(y), e.g. the OCP's).  Obstacles start evenly spread in y over the
    stream, at ``x_init`` (default: midway between start and goal), radius
    ``radius0`` (shrunk where the path would enter them, :func:`feasible_start`);
    radii are kept in [1, 50] m and the path outside every obstacle.

    The cost is a sum of squares, so the fit is Levenberg-Marquardt on the rollout's exact
    Jacobian, with a log barrier (``BARRIER``) that keeps its steps off the obstacles'
    walls.  A trial step is accepted only if it keeps the path outside every obstacle
    and lowers the objective, so every iterate is a valid fit; the one returned is the
    best by the matching cost, never worse than the start.  It stops at the first rule
    of ``CONVERGED`` that holds (FitResult.stop), or at ``max_iter`` accepted steps.
    Two runs whose inputs differ in the last bits (another CPU's SIMD paths) end at
    the same cost to about FTOL."""
    tic = time.perf_counter()
    nlp = fit_nlp(scenario, reference_x, reference_y, n, free_y, mu, radius0, x_init, steps)
    value, step = _lm_functions(nlp)
    z = feasible_start(nlp)
    f, clearance, cost0 = (float(v) for v in value(z))
    build_s = time.perf_counter() - tic
    tic = time.perf_counter()
    best_z, best_cost = z, cost0
    lam, stop, it, history = 1e-3, "iteration_cap", 0, [f]
    if not clearance >= 0:
        stop = "infeasible_start"  # the path runs through an obstacle even at radius 1 m
    while stop == "iteration_cap" and it < max_iter:
        it += 1
        while True:  # damp the Gauss-Newton step until it is feasible and lowers the objective
            trial = np.clip(z + np.asarray(step(z, lam)).ravel(), nlp.lbz, nlp.ubz)
            f_trial, clearance, cost = (float(v) for v in value(trial))
            if np.isfinite(f_trial) and clearance >= 0 and f_trial < f:
                break
            lam *= 4.0
            if lam > LAMBDA_MAX:
                stop = "no_descent"
                break
        if stop != "iteration_cap":
            break
        moved = np.max(np.abs(trial - z) / np.maximum(np.abs(z), 1.0))
        z, f, lam = trial, f_trial, max(lam / 3.0, 1e-12)
        history.append(f)
        if cost < best_cost:  # the best iterate by the matching cost itself
            best_z, best_cost = z, cost
        if len(history) > WINDOW and history[-1 - WINDOW] - f <= FTOL * history[-1 - WINDOW]:
            stop = "cost_decrease"
        elif moved <= XTOL:
            stop = "step"
    solve_s = time.perf_counter() - tic
    return FitResult(nlp.obstacles(best_z), best_cost, cost0, stop in CONVERGED, it, build_s, solve_s, free_y,
                     "Levenberg-Marquardt", stop)


def _nominal_time(scenario) -> float:
    return float(run_apf(scenario).t_f)


def with_obstacles(scenario, obstacles, mu: float = 0.2):
    """The scenario with the fitted pseudo-obstacles added (ellipse repulsions)."""
    extra = tuple(EllipseRepulsive(float(x), float(y), float(r), mu=mu, Q=scenario.apf.Q) for r, x, y in obstacles)
    return scenario.replace(obstacles=scenario.obstacles + extra)
