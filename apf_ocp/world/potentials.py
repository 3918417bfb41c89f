"""Artificial potentials, written once as CasADi expressions of position.

Every potential has ``value(p, goal)`` for a position ``p`` and a goal, both
2-vectors [m] (CasADi symbols or arrays), and returns a scalar expression.  The
compiled model differentiates these exactly (``grad_phi``, ``hess_phi``); no
gradient is written by hand.  The scenario's potential is the sum of one
attractive term and any repulsive terms (:class:`PotentialSum`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca

from ..checks import matrix2, number


def _as_matrix(Q) -> ca.DM:
    return ca.DM(Q) if not isinstance(Q, (int, float)) else ca.DM.eye(2) * float(Q)


class Potential:
    def value(self, p, goal):  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True)
class QuadraticAttractive(Potential):
    """phi = 1/2 (p - goal)^T Q (p - goal), Eq. 2.3 / 3.9.  Q [1/s units of gain]."""
    Q: tuple = ((0.002, 0.0), (0.0, 0.002))

    def value(self, p, goal):
        r = p - goal
        return 0.5 * ca.mtimes([r.T, _as_matrix(self.Q), r])


@dataclass(frozen=True)
class GaussianAttractive(Potential):
    """A Gaussian well at the goal (Eq. 2.1 / 3.10 in spirit).

    phi = -lam * exp(-1/2 [((x - x_o)/sigma_x)^2 + ((y - y_o)/sigma_y)^2]).
    The thesis prints the exponent without squares, which is not a well (it has
    no minimum), and gives no constants; we use the squared form, with
    ``lam`` [m^2/s], ``sigma_x``, ``sigma_y`` [m] as the shaping parameters.
    """
    lam: float = 100.0
    sigma_x: float = 100.0
    sigma_y: float = 100.0

    def value(self, p, goal):
        r = p - goal
        return -self.lam * ca.exp(-0.5 * ((r[0] / self.sigma_x) ** 2 + (r[1] / self.sigma_y) ** 2))


@dataclass(frozen=True)
class HarmonicAttractive(Potential):
    """Uniform flow plus a sink at the goal, Eq. 2.2.

    phi = -U (x cos a + y sin a) + lam/(2 pi) log(sqrt(|p - goal|^2 + eps^2)).
    ``eps`` [m] (default 1e-3) keeps the sink finite at the goal itself.
    """
    lam: float = 2.0 * math.pi
    uniform_speed: float = 0.0
    uniform_angle_deg: float = 0.0
    eps: float = 1e-3

    def value(self, p, goal):
        a = math.radians(self.uniform_angle_deg)
        r = p - goal
        flow = -self.uniform_speed * (p[0] * math.cos(a) + p[1] * math.sin(a))
        return flow + self.lam / (2 * math.pi) * 0.5 * ca.log(r[0] ** 2 + r[1] ** 2 + self.eps ** 2)


@dataclass(frozen=True)
class EllipseRepulsive(Potential):
    """The Listings' ellipse repulsion (Listing B.1 ``rep_grad_pot``).

    phi_r = mu * phi_q(p) / (d(p) - 1),  d = (p - c)^T P (p - c),  P = I / radius^2,
    with phi_q = 1/2 (p - goal)^T Q (p - goal).  The gradient Listing B.1 codes,
    mu/(d - 1) (I - P (p - c) r^T / (d - 1)) Q r, is exactly the gradient of this
    phi_r with r = p - goal.  The Listing passes the absolute position as r (its
    runs all set radius 0, so it never mattered); ``about_origin = true``
    reproduces that, the default measures from the goal so the term vanishes there.
    Defined outside the ellipse (d > 1).
    """
    xc: float
    yc: float
    radius: float
    mu: float = 0.2
    Q: tuple = ((0.002, 0.0), (0.0, 0.002))
    about_origin: bool = False

    def __post_init__(self):
        number(self.xc, "obstacles.xc")
        number(self.yc, "obstacles.yc")
        number(self.radius, "obstacles.radius", positive=True)
        number(self.mu, "obstacles.mu", nonnegative=True)
        matrix2(self.Q, "obstacles.Q")

    def value(self, p, goal):
        return ellipse_repulsion(p, goal, (self.xc, self.yc), self.radius, self.mu, self.Q, self.about_origin)


def ellipse_repulsion(p, goal, center, radius, mu, Q, about_origin=False):
    """The ellipse repulsion's expression (see :class:`EllipseRepulsive`); the
    centre, radius and mu may be CasADi symbols (pseudo-obstacle fitting)."""
    c = ca.vertcat(center[0], center[1])
    d = ca.sumsqr(p - c) / radius ** 2
    r = p if about_origin else p - goal
    # d -> 1 at the ellipse; inside (d < 1) the Listing's form changes sign into an
    # infinitely deep well, so the divisor is kept at 1e-3 or more: a steep wall, finite
    return mu * 0.5 * ca.mtimes([r.T, _as_matrix(Q), r]) / ca.fmax(d - 1, 1e-3)


@dataclass(frozen=True)
class ExponentialRepulsive(Potential):
    """phi_r = lam exp(-(p - c)^T N (p - c) / sigma), Eq. 2.4 (N = n I or a 2x2 matrix)."""
    xc: float
    yc: float
    lam: float = 1.0
    N: tuple = ((1.0, 0.0), (0.0, 1.0))
    sigma: float = 100.0

    def __post_init__(self):
        number(self.xc, "obstacles.xc")
        number(self.yc, "obstacles.yc")
        number(self.lam, "obstacles.lambda", nonnegative=True)
        matrix2(self.N, "obstacles.N")
        number(self.sigma, "obstacles.sigma", positive=True)

    def value(self, p, goal):
        r = p - ca.DM([self.xc, self.yc])
        return self.lam * ca.exp(-ca.mtimes([r.T, _as_matrix(self.N), r]) / self.sigma)


@dataclass(frozen=True)
class InverseDistanceRepulsive(Potential):
    """phi_r = lam / sqrt(|p - c|^2 + eps^2), Eq. 2.5 (eps = 0 is the thesis's form)."""
    xc: float
    yc: float
    lam: float = 1.0
    eps: float = 0.0

    def __post_init__(self):
        number(self.xc, "obstacles.xc")
        number(self.yc, "obstacles.yc")
        number(self.lam, "obstacles.lambda", nonnegative=True)
        number(self.eps, "obstacles.eps", nonnegative=True)

    def value(self, p, goal):
        r = p - ca.DM([self.xc, self.yc])
        return self.lam / ca.sqrt(ca.sumsqr(r) + self.eps ** 2)


@dataclass(frozen=True)
class PotentialSum(Potential):
    """phi = phi_a + sum(phi_r): the scenario's total potential."""
    terms: tuple = field(default_factory=tuple)

    def value(self, p, goal):
        total = 0
        for term in self.terms:
            total = total + term.value(p, goal)
        return total


@dataclass(frozen=True, eq=False)
class TimeToGoAttractive(Potential):
    """phi = 1/2 q (V T(p))^2: the time-to-go field T [s] (:mod:`apf_ocp.time_to_go`) as a
    navigation potential.  V T is a distance [m] (the Euclidean one in still water, where
    phi is the quadratic potential of matrix q I), so the APF's gains carry over; squared,
    so that its gradient q V^2 T grad T vanishes at the goal.  T has no local minima (a
    value function), and neither has phi.  ``time_to_go`` is T's CasADi Function of the
    position (the goal is the field's own)."""
    time_to_go: object
    speed: float
    q: float

    def value(self, p, goal):
        distance = self.speed * self.time_to_go(p)
        return 0.5 * self.q * distance * distance


ATTRACTIVE_TYPES = {"quadratic": QuadraticAttractive, "gaussian": GaussianAttractive,
                    "harmonic": HarmonicAttractive, "time_to_go": TimeToGoAttractive}
REPULSIVE_TYPES = {"ellipse": EllipseRepulsive, "exponential": ExponentialRepulsive,
                   "inverse_distance": InverseDistanceRepulsive}


@dataclass(frozen=True)
class IslandRepulsive(Potential):
    """phi = 1/2 w g rho (rho/d - 1)^2 for d < rho, else 0 (Khatib's FIRAS form, Eq. 2.5's
    family), with d the island's distance from the shore [m] (``island.clearance``,
    floored at rho/1000), rho = ``range`` [m], w = ``weight`` and g = ``scale`` (the
    attractive gradient's size at the island, so the push is relative to the pull)."""
    island: object
    weight: float
    range: float
    scale: float

    def value(self, p, goal):
        d = ca.fmax(self.island.clearance(p), 1e-3 * self.range)
        push = 0.5 * self.weight * self.scale * self.range * (self.range / d - 1.0) ** 2
        return ca.if_else(d < self.range, push, 0.0)
