"""Pseudo-obstacle fitting (Section 3.4, Table 3.5) through a differentiable APF rollout.

The thesis placed n pseudo-obstacles (ellipse repulsions, Listing B.1) so that
the APF trajectory matches the OCP trajectory, by optimising their radii and x
(fixed y) or radii, x and y (free y); each of its runs took over 300 s.  Here
the whole closed-loop rollout, APF law and plant, is one CasADi graph
(``mapaccum`` over a step Function), so the matching cost has exact gradients
through every step and IPOPT solves the fit directly.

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

from .errors import ScenarioError
from .guidance.apf import apf_delta_v, run_apf
from .model import compile_model
from .potentials import EllipseRepulsive, ellipse_repulsion
from .simulate import initial_state
from .vehicles import Motorboat, Sailboat


@dataclass
class FitResult:
    obstacles: list          # [(radius, x, y), ...]
    cost: float
    initial_cost: float
    success: bool
    iterations: int
    build_s: float
    solve_s: float
    free_y: bool
    status: str = ""

    def to_dict(self):
        return {"obstacles": [list(map(float, o)) for o in self.obstacles], "cost": self.cost,
                "initial_cost": self.initial_cost, "success": self.success, "iterations": self.iterations,
                "build_s": self.build_s, "solve_s": self.solve_s, "free_y": self.free_y, "status": self.status}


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


def fit_pseudo_obstacles(scenario, reference_x, reference_y, n: int = 3, free_y: bool = False,
                         mu: float = 0.2, radius0: float = 10.0, x_init: float | None = None,
                         steps: int | None = None, max_iter: int = 150,
                         hessian: str = "limited-memory") -> FitResult:
    """Place ``n`` pseudo-obstacles so the scenario's APF path matches the reference
    path (x(y), e.g. the OCP's).  Obstacles start evenly spread in y over the
    stream, at ``x_init`` (default: midway between start and goal), radius
    ``radius0``; radii are kept in [1, 50] m and the path outside every obstacle."""
    tic = time.perf_counter()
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
    p0 = np.ravel([[radius0, xi, y] for y in ys])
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
    cost = ca.sum2(w * err ** 2) + 10.0 * ca.sum2(bump * (xs - scenario.goal[0]) ** 2)
    g = []
    for i in range(n):  # the path stays outside each ellipse (d >= 1.05) while before the bank
        c = ca.vertcat(params[3 * i + 1], params[3 * i + 2])
        d = ((xs - c[0]) ** 2 + (yk - c[1]) ** 2) / params[3 * i] ** 2
        g.append((d - 1.05).T)
    lbz, ubz = [], []
    for i in range(n):
        lbz += [1.0, -1e3] + ([-0.25 * h] if free_y else [])
        ubz += [50.0, 1e3] + ([1.25 * h] if free_y else [])
    z0 = np.ravel([[p0[3 * i], p0[3 * i + 1]] + ([p0[3 * i + 2]] if free_y else []) for i in range(n)])
    nlp = {"x": z, "f": cost, "g": ca.vertcat(*g)}
    solver = ca.nlpsol("fit", "ipopt", nlp, {"print_time": False, "ipopt": {
        "print_level": 0, "sb": "yes", "hessian_approximation": hessian, "max_iter": max_iter,
        "tol": 1e-4, "acceptable_tol": 1e-2, "acceptable_iter": 10}})
    f0 = float(ca.Function("f", [z], [cost])(z0))
    build_s = time.perf_counter() - tic
    tic = time.perf_counter()
    out = solver(x0=z0, lbx=lbz, ubx=ubz, lbg=0.0, ubg=np.inf)
    solve_s = time.perf_counter() - tic
    stats = solver.stats()
    zs = np.asarray(out["x"]).ravel()
    obstacles = [(zs[3 * i], zs[3 * i + 1], zs[3 * i + 2]) if free_y else (zs[2 * i], zs[2 * i + 1], ys[i])
                 for i in range(n)]
    status = str(stats.get("return_status", ""))
    ok = bool(stats["success"]) or status == "Solved_To_Acceptable_Level"
    return FitResult(obstacles, float(out["f"]), f0, ok, int(stats["iter_count"]), build_s, solve_s, free_y,
                     status)


def _nominal_time(scenario) -> float:
    return float(run_apf(scenario).t_f)


def with_obstacles(scenario, obstacles, mu: float = 0.2):
    """The scenario with the fitted pseudo-obstacles added (ellipse repulsions)."""
    extra = tuple(EllipseRepulsive(float(x), float(y), float(r), mu=mu, Q=scenario.apf.Q) for r, x, y in obstacles)
    return scenario.replace(obstacles=scenario.obstacles + extra)
