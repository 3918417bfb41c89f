"""Discrete models (x, u, dt) -> x_next: RK4 on any dynamics, and the thesis's
closed-form step in the parabolic stream (Appendix A, Listings B.1, B.6, B.8).

The plant, the OCP and the hybrid all take their steps from here.
"""
from __future__ import annotations

import casadi as ca

from ..errors import ScenarioError
from ..world.fields import ParabolicStream, SumField


def rk4(f, x, u, dt, substeps, t=0.0):
    """``substeps`` classic RK4 steps of length dt/substeps with the control held,
    from time t [s]; ``f(x, u, t)`` is the state derivative (Eq. 3.13's fields may
    change in time: each stage sees its own time)."""
    h = dt / substeps
    for i in range(substeps):
        ti = t + i * h
        k1 = f(x, u, ti)
        k2 = f(x + h / 2 * k1, u, ti + h / 2)
        k3 = f(x + h / 2 * k2, u, ti + h / 2)
        k4 = f(x + h * k3, u, ti + h)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def rk4_path(f, x, u, dt, substeps, t=0.0) -> list:
    """The states after each of ``substeps`` RK4 steps (the first entry is x)."""
    h = dt / substeps
    out = [x]
    for i in range(substeps):
        out.append(rk4(f, out[-1], u, h, 1, t + i * h))
    return out


def step_function(dynamics: ca.Function, substeps: int, name: str = "step") -> ca.Function:
    """(x, u, dt, t) -> x_next by RK4 with ``substeps`` substeps on ``dynamics(x, u, t)``."""
    nx, nu = dynamics.size1_in(0), dynamics.size1_in(1)
    x, u, dt, t = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("dt"), ca.SX.sym("t")
    return ca.Function(name, [x, u, dt, t], [rk4(dynamics, x, u, dt, substeps, t)], ["x", "u", "dt", "t"],
                       ["x_next"])


def parabolic_part(current) -> ParabolicStream | None:
    """The parabolic stream (Eq. 3.1) inside a current, or None."""
    if isinstance(current, ParabolicStream):
        return current
    if isinstance(current, SumField):
        for part in current.parts:
            if isinstance(part, ParabolicStream):
                return part
    return None


def parabolic_stream_step(x, ax, ay, dT, h, vrm):
    """One step of constant acceleration (ax, ay) in the parabolic stream of width
    h [m] and peak vrm [m/s]: Eq. A.3, A.7 and A.10, the exact integral of
    4 vrm y(t)(h - y(t))/h^2 along y(t) = y0 + v0 t + ay t^2/2 (Listings B.1, B.6, B.8)."""
    x0, y0, u0, v0 = x[0], x[1], x[2], x[3]
    stream_integral = (h * (y0 * dT + v0 * dT ** 2 / 2 + ay * dT ** 3 / 6)
                       - (y0 ** 2 * dT + y0 * v0 * dT ** 2 + (v0 ** 2 + y0 * ay) * dT ** 3 / 3
                          + v0 * ay * dT ** 4 / 4 + ay ** 2 * dT ** 5 / 20))
    return ca.vertcat(x0 + dT * (u0 + dT / 2 * ax) + 4 * vrm / h ** 2 * stream_integral,
                      y0 + dT * (v0 + dT / 2 * ay),
                      u0 + dT * ax,
                      v0 + dT * ay)


def thesis_step(scenario, accel: ca.Function, nu: int, scale: float) -> ca.Function:
    """The closed-form step of Appendix A (Eq. A.3, A.7, A.10) as Listing B.6 codes it.

    ``accel(x, u)`` is the vehicle's own acceleration (no current term), held over
    dT; the stream is the scenario's parabolic part scaled by ``scale`` (the
    planner's knowledge).  The sandbars are not in it (the Listings' x-update has
    no sandbar term), which is the difference between this discretization and the
    full model.
    """
    stream = parabolic_part(scenario.current)
    if stream is None or not scenario.vehicle.has_velocity_state:
        raise ScenarioError("the thesis discretization needs a parabolic stream and a motorboat or sailboat",
                            "ocp.discretization", scenario.source)
    x, u, dT, t = ca.SX.sym("x", 4), ca.SX.sym("u", nu), ca.SX.sym("dT"), ca.SX.sym("t")
    a = accel(x, u)
    x_next = parabolic_stream_step(x, a[0], a[1], dT, stream.width, scale * stream.u_max)
    return ca.Function("thesis_step", [x, u, dT, t], [x_next], ["x", "u", "dt", "t"], ["x_next"])
