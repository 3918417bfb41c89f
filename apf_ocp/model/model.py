"""The one place that turns a :class:`Scenario` into compiled CasADi Functions.

Every consumer (APF laws, simulator, OCP, hybrid, code generation, plots) calls
these Functions; nothing re-implements the dynamics or a derivative.  All
Functions are pure SX graphs (a user's Python callable is traced once here), so
each can be code-generated to C.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .discretization import rk4, rk4_path
from ..world.fields import LocalWind, ScaledField
from ..world.gridded import grid_fields
from ..scenario.scenario import Scenario

#: RK4 substeps per call of ``step``: on the Table 3.1 field the error against a
#: tight integrator is below 1e-10 m at dt = 0.1 s and about 1e-7 m at dt = 0.5 s,
#: far below the reported digits (tests/test_model.py checks it).
RK4_SUBSTEPS = 8


@dataclass(frozen=True, eq=False)
class Model:
    """Compiled Functions of one scenario (see :func:`compile_model`).

    Functions (r is the 2-vector position [m], x the state, u the control, t the
    absolute time [s] from the start of the mission, the last input of every
    Function that a field can depend on):

    - ``current(r, t) -> (u, v)`` the true current [m/s], Eq. 3.1-3.4;
    - ``current_jacobian(r, t) -> J`` its 2x2 Jacobian d(u, v)/dr [1/s];
    - ``planner_current(r, t) -> (u, v)`` the guidance's model of it (scaled, or
      its own field: ``Scenario.planner_current``, a forecast);
    - ``planner_current_rate(r, t) -> dU/dt`` the partial time derivative of the
      planner's current [m/s^2] (0 in a steady field);
    - ``phi(r)``, ``grad_phi(r)``, ``hess_phi(r)`` the guidance potential at the
      scenario's goal, its exact gradient and Hessian (CasADi AD);
    - ``phi_goal(r, goal)``, ``grad_phi_goal(r, goal)`` the same with the goal as input;
    - ``dynamics(x, u, t) -> xdot`` the vehicle in the true current and wind;
    - ``planner_dynamics(x, u, t)`` the vehicle in the planner's current;
    - ``ground_velocity(x, u, t) -> v`` dx/dt, dy/dt [m/s];
    - ``step(x, u, dt, t) -> x_next`` RK4 with ``RK4_SUBSTEPS`` substeps from time
      t, control held;
    - ``planner_step(x, u, dt, t)`` the same in the planner's current;
    - ``step_path(x, u, dt, t) -> (x_next, positions)`` the plant's step with the
      positions at its RK4 substeps (2 x RK4_SUBSTEPS + 1), for collision checks.

    ``steady`` is True when nothing depends on t (then every figure is the same
    for any t); ``grids`` the true current's and wind's gridded data (whose extent
    ends a run), ``planner_grids`` the planner's.
    """
    scenario: Scenario
    knowledge_scale: float
    nx: int
    nu: int
    current: ca.Function
    current_jacobian: ca.Function
    planner_current: ca.Function
    phi: ca.Function
    grad_phi: ca.Function
    hess_phi: ca.Function
    phi_goal: ca.Function
    grad_phi_goal: ca.Function
    dynamics: ca.Function
    planner_dynamics: ca.Function
    ground_velocity: ca.Function
    step: ca.Function
    planner_step: ca.Function
    step_path: ca.Function
    planner_current_rate: ca.Function
    steady: bool
    grids: tuple
    planner_grids: tuple

    def control_bounds(self):
        return self.scenario.vehicle.control_bounds(self.scenario.wind)


def _build(scenario: Scenario, scale: float) -> Model:
    vehicle, wind = scenario.vehicle, scenario.wind
    nx, nu = len(vehicle.states), len(vehicle.controls)
    r = ca.SX.sym("r", 2)
    goal = ca.SX.sym("goal", 2)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    dt = ca.SX.sym("dt")
    t = ca.SX.sym("t")

    def field_fn(field, name):
        cu, cv = field.velocity(r[0], r[1], t)
        return ca.Function(name, [r, t], [ca.vertcat(cu, cv)], ["r", "t"], ["uv"])

    current = field_fn(scenario.current, "current")
    planner_base = scenario.planner_current if scenario.planner_current is not None else scenario.current
    planner_field = planner_base if scale == 1.0 else ScaledField(planner_base, scale)
    planner_current = field_fn(planner_field, "planner_current")
    current_jacobian = ca.Function("current_jacobian", [r, t], [ca.jacobian(current(r, t), r)], ["r", "t"], ["J"])
    planner_current_rate = ca.Function("planner_current_rate", [r, t], [ca.jacobian(planner_current(r, t), t)],
                                       ["r", "t"], ["dUdt"])

    potential = scenario.potential()
    phi_expr = potential.value(r, goal)
    grad_expr = ca.gradient(phi_expr, r)
    hess_expr = ca.jacobian(grad_expr, r)
    g0 = ca.DM(scenario.goal)
    phi_goal = ca.Function("phi_goal", [r, goal], [phi_expr], ["r", "goal"], ["phi"])
    grad_phi_goal = ca.Function("grad_phi_goal", [r, goal], [grad_expr], ["r", "goal"], ["grad"])
    phi = ca.Function("phi", [r], [ca.substitute(phi_expr, goal, g0)], ["r"], ["phi"])
    grad_phi = ca.Function("grad_phi", [r], [ca.substitute(grad_expr, goal, g0)], ["r"], ["grad"])
    hess_phi = ca.Function("hess_phi", [r], [ca.substitute(hess_expr, goal, g0)], ["r"], ["hess"])

    local_wind = None
    if wind is not None:  # a steady wind stays numbers, so today's expressions are unchanged
        local_wind = wind.at(x[0], x[1], t) if wind.varies else LocalWind(wind.speed, wind.direction)

    def dyn_fn(cur, name):
        c = cur(x[:2], t)
        return ca.Function(name, [x, u, t], [vehicle.dynamics(x, u, (c[0], c[1]), local_wind)],
                           ["x", "u", "t"], ["xdot"])

    dynamics = dyn_fn(current, "dynamics")
    planner_dynamics = dyn_fn(planner_current, "planner_dynamics")
    ground_velocity = ca.Function("ground_velocity", [x, u, t], [dynamics(x, u, t)[:2]], ["x", "u", "t"], ["v"])
    step = ca.Function("step", [x, u, dt, t], [rk4(dynamics, x, u, dt, RK4_SUBSTEPS, t)],
                       ["x", "u", "dt", "t"], ["x_next"])
    planner_step = ca.Function("planner_step", [x, u, dt, t],
                               [rk4(planner_dynamics, x, u, dt, RK4_SUBSTEPS, t)], ["x", "u", "dt", "t"], ["x_next"])
    path = rk4_path(dynamics, x, u, dt, RK4_SUBSTEPS, t)  # the same arithmetic as step, every substep kept
    step_path = ca.Function("step_path", [x, u, dt, t], [path[-1], ca.horzcat(*[p[:2] for p in path])],
                            ["x", "u", "dt", "t"], ["x_next", "positions"])
    steady = not (ca.depends_on(dynamics(x, u, t), t) or ca.depends_on(planner_dynamics(x, u, t), t))
    grids = tuple(grid_fields(scenario.current)) + (tuple(grid_fields(wind.field)) if wind and wind.field else ())
    planner_grids = tuple(grid_fields(planner_base))
    return Model(scenario, scale, nx, nu, current, current_jacobian, planner_current, phi, grad_phi,
                 hess_phi, phi_goal, grad_phi_goal, dynamics, planner_dynamics, ground_velocity,
                 step, planner_step, step_path, planner_current_rate, steady, grids, planner_grids)


def compile_model(scenario: Scenario, knowledge_scale: float | None = None) -> Model:
    """Compile (once per scenario and planner knowledge) the scenario's Functions.

    ``knowledge_scale`` is the planner's knowledge of the current (1 full, 0
    none); it defaults to the scenario's ``apf.current_knowledge``.
    """
    if not isinstance(scenario, Scenario):
        from ..errors import ScenarioError
        raise ScenarioError(f"expected a Scenario, got {type(scenario).__name__}", source="<python>")
    scale = scenario.apf.knowledge_scale if knowledge_scale is None else float(knowledge_scale)
    # The cache lives on the scenario, so it goes with it (a Model refers back to its scenario).
    per_scenario = scenario.__dict__.setdefault("_compiled_models", {})
    if scale not in per_scenario:
        per_scenario[scale] = _build(scenario, scale)
    return per_scenario[scale]


def ground_frame(planner: Model, nx: int) -> ca.Function:
    """``(x, t) -> x`` with a velocity through the water replaced by the ground velocity
    (water velocity + the planner's current at x, t), so the OCP's terminal velocity is
    ``mission.goal_velocity`` over the ground: a boat stops over the ground where a
    current flows (for vehicles whose states 2 and 3 are the velocity through the water)."""
    x, t = ca.SX.sym("x", nx), ca.SX.sym("t")
    cur = planner.planner_current(x[:2], t)
    return ca.Function("ground_frame", [x, t], [ca.vertcat(x[:2], x[2] + cur[0], x[3] + cur[1], x[4:])])
