"""Convexified control sets: a vehicle's controls written in the effect they have.

The sailboat's wind push over its +-90 deg sail range is a circle, and the heading
boat's velocity through the water is one too; over the disk they bound, the
dynamics are linear in the control and the minimum-time OCP has far fewer local
optima (see apf_ocp.ocp and docs/ocp.md).  The vehicles build their
:class:`Relaxation` in :meth:`apf_ocp.world.vehicles.Vehicle.relaxation`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Relaxation:
    """A vehicle's control set, convexified: the same dynamics written in an
    *effect* variable (the wind's push, the velocity through the water) that
    enters linearly, with its nonconvex set (a circle) replaced by the disk it
    bounds.  For minimum time the relaxed optimum lies on the circle, so the
    relaxation is exact; its value is that it has far fewer local optima, so
    it is the default way into the original problem (see apf_ocp.ocp).

    ``controls`` names the relaxed controls, ``lbu``/``ubu`` box them,
    ``path(w)`` gives g(w) <= 0, ``dynamics(state, w, current)`` the state
    derivative; ``control_map(w)`` (CasADi) maps a relaxed control back to the
    vehicle's controls and ``effect_map(u)`` the vehicle's controls to the relaxed
    one; ``to_controls(rows)`` and ``from_controls(rows)`` apply them to NumPy rows.
    """
    controls: tuple
    lbu: tuple
    ubu: tuple
    center: tuple
    radius: float
    dynamics: object
    control_map: object
    effect_map: object

    def path(self, w):
        return [(w[0] - self.center[0]) ** 2 + (w[1] - self.center[1]) ** 2 - self.radius ** 2]

    @cached_property
    def _control_fn(self) -> ca.Function:
        w = ca.SX.sym("w", len(self.controls))
        return ca.Function("to_controls", [w], [self.control_map(w)])

    @cached_property
    def _effect_fn(self) -> ca.Function:
        u = ca.SX.sym("u", self._control_fn.size1_out(0))
        return ca.Function("from_controls", [u], [self.effect_map(u)])

    def to_controls(self, rows):
        """Relaxed rows (n, len(controls)) -> the vehicle's control rows."""
        return _map_rows(self._control_fn, rows)

    def from_controls(self, rows):
        """The vehicle's control rows -> relaxed rows."""
        return _map_rows(self._effect_fn, rows)


def _map_rows(fn: ca.Function, rows) -> np.ndarray:
    rows = np.atleast_2d(np.asarray(rows, float))
    return np.asarray(fn(rows.T)).T  # a Function called on n columns evaluates each


def push_circle(wind):
    """The wind's push W cos(theta - beta) (cos theta, sin theta) over theta in
    [beta - 90, beta + 90] deg is the circle of radius W/2 about (W/2)(cos beta,
    sin beta), met once, at polar angle 2 theta - beta (Eq. 3.7, A.1)."""
    beta = wind.direction
    center = (0.5 * wind.speed * math.cos(beta), 0.5 * wind.speed * math.sin(beta))

    def sail_angle(push_x, push_y):  # CasADi: the polar angle about the centre, within pi of beta
        phi = ca.atan2(push_y - center[1], push_x - center[0])
        wrapped = ca.atan2(ca.sin(phi - beta), ca.cos(phi - beta))
        return 0.5 * (beta + wrapped + beta)
    return center, 0.5 * wind.speed, sail_angle


def line_exits(center, radius: float, drag: float, direction, samples: int = 5, floor: float = 0.02):
    """(a+, a-) [m/s^2]: where the line through the origin along the unit vector
    ``direction`` (CasADi) leaves the sailboat's effect set, forwards and backwards:
    the capsule of the push disk (``radius`` about ``center``) swept down by the drag
    0..``drag`` along -y.  Its exit is the farthest of the disks about center - delta (0, 1),
    delta sampled over [0, drag] (a slight under-estimate between the samples).  Each is at
    least ``floor`` times the radius, so that a cost dividing by it stays finite."""
    ends = []
    for sign in (1.0, -1.0):
        e, exits = sign * direction, []
        for k in range(samples):
            c = ca.DM(center) - ca.DM([0.0, drag * k / max(samples - 1, 1)])
            b = ca.dot(e, c)
            disc = b ** 2 - float(ca.sumsqr(c)) + radius ** 2
            exits.append(ca.if_else(disc > 0, b + ca.sqrt(ca.fmax(disc, 1e-12)), 0))
        ends.append(ca.fmax(ca.mmax(ca.vertcat(*exits)), floor * radius))
    return ends[0], ends[1]
