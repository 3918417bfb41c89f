"""The RH NLP's cost-to-go at the horizon's end (``hybrid.terminal``), the sound
formulation's: the APF potential phi_a, or the time-to-go field T, each with a term
that asks the velocity at the horizon's end to be one the vehicle can still brake from.

- "apf": phi_a(r) + rho/2 |r' - v_des|^2, v_des along -grad phi (Eq. 4.1 + velocity);
- "time_to_go": T(r) + rho/2 |r' - v_des|^2, v_des along the field's optimal ground
  velocity U + V a, a = -grad T / |grad T|.  T is the time left after the horizon,
  so the NLP minimises the whole time to the goal: a receding horizon with a
  value-function terminal cost (docs/time_to_go.md).

In both, the speed of v_des is capped at sqrt(2 eta a_brake d): what the vehicle can
still brake from at distance d.
"""
from __future__ import annotations

import casadi as ca

from ..errors import ScenarioError
from ..time_to_go import cached_time_to_go


def braking_speed(scenario, model, r, rdot, goal, relaxation=None, t=0.0):
    """sqrt(2 eta a_eff d) (SX): the speed the vehicle can still brake from at distance d.

    a_brake is the vehicle's best deceleration along the goal direction e, net of
    the current's own acceleration along the path q = J_U r' (crossing a shear the
    ground velocity changes by itself): a_eff = sqrt(a^2 - |q_perp|^2) - q.e."""
    hyb = scenario.hybrid
    d = ca.sqrt(ca.sumsqr(r - goal) + 1e-4)
    e = (goal - r) / ca.sqrt(ca.sumsqr(goal - r) + 1e-6)
    q = ca.mtimes(ca.jacobian(model.planner_current(r, t), r), rdot)
    q_perp = q - ca.dot(q, e) * e
    a = scenario.vehicle.braking_accel(e, relaxation)
    a_eff = ca.fmax(ca.sqrt(ca.fmax(a ** 2 - ca.sumsqr(q_perp), 0) + 1e-12) - ca.dot(q, e), 0.25 * a)
    return ca.sqrt(2 * hyb.brake_margin * ca.fmax(a_eff, 1e-3) * d)


def desired_velocity(scenario, model, r, rdot, goal, relaxation=None, t=0.0):
    """v_des(r, r'): the APF direction at a speed the vehicle can brake from (SX)."""
    grad = model.grad_phi_goal(r, goal)
    ng = ca.sqrt(ca.sumsqr(grad) + 1e-12)
    speed = ca.fmin(scenario.hybrid.gain * ng, braking_speed(scenario, model, r, rdot, goal, relaxation, t))
    return -grad / ng * speed


def terminal_cost(scenario, planner, relaxation=None):
    """``cost(x_N, p)`` for :class:`~apf_ocp.transcription.MultipleShooting`, p = [x, goal,
    t0]: the cost-to-go at the horizon's end t0 + h (see the module docstring)."""
    hyb, nx = scenario.hybrid, planner.nx
    if hyb.terminal == "time_to_go" and scenario.vehicle.sails:
        raise ScenarioError('hybrid.terminal = "time_to_go" covers the motorboat so far (the sailboat plans in '
                            "push space, and its field's speed depends on the heading)", "hybrid.terminal",
                            scenario.source)
    field = cached_time_to_go(scenario, knowledge_scale=hyb.knowledge_scale) if hyb.terminal == "time_to_go" else None

    def cost(xN, p):
        r, g, tN = xN[:2], p[nx:nx + 2], p[-1] + hyb.horizon
        current = planner.planner_current(r, tN)
        v = xN[2:4] + current
        if field is None:
            v_des = desired_velocity(scenario, planner, r, v, g, relaxation, tN)
            return planner.phi_goal(r, g) + 0.5 * hyb.velocity_weight * ca.sumsqr(v - v_des)
        T = field.at()(r)
        grad = ca.gradient(T, r)
        ground = current - field.speed * grad / ca.sqrt(ca.sumsqr(grad) + 1e-12)
        speed = ca.sqrt(ca.sumsqr(ground) + 1e-12)
        v_des = ground / speed * ca.fmin(speed, braking_speed(scenario, planner, r, v, g, relaxation, tN))
        return T + 0.5 * hyb.velocity_weight * ca.sumsqr(v - v_des)
    return cost
