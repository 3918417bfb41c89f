"""Scenarios: what is simulated (current, wind, vehicle, mission, obstacles, APF settings).

A :class:`Scenario` is built in Python or read from a TOML file by
:func:`load_scenario`.  Both paths go through the same checks; every problem is a
:class:`~apf_ocp.errors.ScenarioError` naming the file, the dotted key and what is
wrong.  Unknown keys are rejected with a "did you mean" hint.  The file format is
documented in docs/scenarios.md.
"""
from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass, replace
from typing import Any

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from . import fields as F
from . import potentials as P
from .errors import ScenarioError
from .vehicles import INF, VEHICLE_TYPES, HeadingBoat, KinematicSailboat, Motorboat, Sailboat, Vehicle

from .checks import _boolean, _choice, _knowledge, _matrix2, _number, _string, _vector2  # noqa: E402


# ---------------------------------------------------------------- settings


@dataclass(frozen=True)
class Mission:
    """Boundary conditions and when a run ends.

    ``finish = "line"`` ends a run when the vehicle reaches the goal's y (the far
    bank in the thesis), within ``finish_tol`` [m]; ``"goal"`` when it is within
    ``goal_tol`` [m] of the goal at a speed below ``speed_tol`` [m/s].  A run also
    ends at ``t_max`` [s].  A run has converged when its final position is within
    ``goal_tol`` and its final ground speed within ``speed_tol``.
    """
    start_velocity: tuple = (0.0, 0.0)
    goal_velocity: tuple = (0.0, 0.0)
    t_max: float = 300.0
    finish: str = "line"
    finish_tol: float = 0.1
    goal_tol: float = 1.0
    speed_tol: float = 0.5

    def __post_init__(self):
        _vector2(self.start_velocity, "mission.start_velocity")
        _vector2(self.goal_velocity, "mission.goal_velocity")
        _number(self.t_max, "mission.t_max", positive=True)
        _choice(self.finish, "mission.finish", ("line", "goal"))
        for name in ("finish_tol", "goal_tol", "speed_tol"):
            _number(getattr(self, name), f"mission.{name}", positive=True)


@dataclass(frozen=True)
class APFSettings:
    """Baseline APF guidance, as Listings B.1/B.2 (all keys of ``[apf]``).

    delta-v = -gain * grad(phi) - v per step of ``dt`` [s]; with ``saturate`` the
    step is limited to the vehicle's accel_max * dt.  ``threshold_deg`` is the
    control threshold (no update while v is within that angle of -grad phi).
    ``current_knowledge`` is what the guidance assumes of the current: "none"
    (the thesis), "full", or a scale factor.  ``sail_solve`` picks how the
    sailboat's sail angle is found: "delta_v" solves for the commanded delta-v,
    "thesis" reproduces Listing B.2 (which solves for the new velocity).
    Local minima: a *stall* is ``stall_window`` steps in a row below
    ``stall_speed`` [m/s] away from the goal; an *oscillation* is three
    reversals of the commanded delta-v within ``stall_window`` steps; with
    ``escape`` the law then adds ``escape_speed`` [m/s] across -grad phi to
    delta-v (the literature's escape perturbation) until it moves on.
    """
    attractive: str = "quadratic"
    Q: tuple = ((0.002, 0.0), (0.0, 0.002))
    gain: float = 100.0
    dt: float = 0.1
    saturate: bool = True
    threshold_deg: float = 1e-5
    current_knowledge: Any = "none"
    gaussian_lambda: float = 100.0
    gaussian_sigma: tuple = (100.0, 100.0)
    harmonic_lambda: float = 2.0 * math.pi
    harmonic_uniform_speed: float = 0.0
    harmonic_uniform_angle_deg: float = 0.0
    sail_solve: str = "delta_v"
    use_drag: bool = False
    stall_speed: float = 0.05
    stall_window: int = 20
    escape: bool = False
    escape_speed: float = 1.0

    def __post_init__(self):
        _choice(self.attractive, "apf.attractive", tuple(P.ATTRACTIVE_TYPES))
        _matrix2(self.Q, "apf.Q")
        _number(self.gain, "apf.gain", positive=True)
        _number(self.dt, "apf.dt", positive=True, hi=100.0)
        _boolean(self.saturate, "apf.saturate")
        _number(self.threshold_deg, "apf.threshold_deg", nonnegative=True, hi=180.0)
        _knowledge(self.current_knowledge, "apf.current_knowledge")
        _number(self.gaussian_lambda, "apf.gaussian_lambda", positive=True)
        sx, sy = _vector2(self.gaussian_sigma, "apf.gaussian_sigma")
        _number(sx, "apf.gaussian_sigma[0]", positive=True)
        _number(sy, "apf.gaussian_sigma[1]", positive=True)
        _number(self.harmonic_lambda, "apf.harmonic_lambda", positive=True)
        _number(self.harmonic_uniform_speed, "apf.harmonic_uniform_speed")
        _number(self.harmonic_uniform_angle_deg, "apf.harmonic_uniform_angle_deg")
        _choice(self.sail_solve, "apf.sail_solve", ("delta_v", "thesis"))
        _boolean(self.use_drag, "apf.use_drag")
        _number(self.stall_speed, "apf.stall_speed", nonnegative=True)
        _integer(self.stall_window, "apf.stall_window", lo=2, hi=100000)
        _boolean(self.escape, "apf.escape")
        _number(self.escape_speed, "apf.escape_speed", positive=True)

    @property
    def knowledge_scale(self) -> float:
        return _knowledge(self.current_knowledge, "apf.current_knowledge")

    def attractive_potential(self) -> P.Potential:
        if self.attractive == "quadratic":
            return P.QuadraticAttractive(Q=_matrix2(self.Q, "apf.Q"))
        if self.attractive == "gaussian":
            sx, sy = self.gaussian_sigma
            return P.GaussianAttractive(lam=self.gaussian_lambda, sigma_x=sx, sigma_y=sy)
        return P.HarmonicAttractive(lam=self.harmonic_lambda, uniform_speed=self.harmonic_uniform_speed,
                                    uniform_angle_deg=self.harmonic_uniform_angle_deg)


@dataclass(frozen=True)
class OCPSettings:
    """The minimum-time OCP (all keys of ``[ocp]``), Eq. 3.8 by direct multiple shooting.

    ``nodes`` control intervals with piecewise-constant controls; ``discretization``
    "rk4" integrates the full model with ``substeps`` RK4 steps per interval,
    "thesis" uses the closed-form step of Appendix A / Listing B.6 (parabolic
    stream only: the Listings' x-update ignores the sandbars).  ``solver`` is
    "ipopt", "fatrop" or "sqpmethod".  ``knows_current``: true (full), false (the
    thesis's "propagated OCP": plan without the current, apply open loop), or a
    scale factor.  ``starts``: initial guesses tried (1 = the default guess only);
    the best local optimum is returned.  ``banks`` keeps 0 <= y <= width.
    ``t_f_max`` [s] bounds the final time (Listing B.4 uses 200).
    ``free_final_x`` leaves the final x free (Section 3.3's trajectory matching).
    """
    nodes: int = 30
    solver: str = "ipopt"
    discretization: str = "rk4"
    substeps: int = 1
    knows_current: Any = True
    starts: int = 3
    initial_guess: str = "auto"
    banks: bool = True
    t_f_guess: float = 0.0
    t_f_max: float = 200.0
    max_iter: int = 1000
    tol: float = 1e-8
    free_final_x: bool = False

    def __post_init__(self):
        _boolean(self.free_final_x, "ocp.free_final_x")
        _integer(self.nodes, "ocp.nodes", lo=2, hi=5000)
        _choice(self.solver, "ocp.solver", OCP_SOLVERS)
        _choice(self.discretization, "ocp.discretization", ("rk4", "thesis"))
        _integer(self.substeps, "ocp.substeps", lo=1, hi=100)
        _knows(self.knows_current, "ocp.knows_current")
        _integer(self.starts, "ocp.starts", lo=1, hi=64)
        _choice(self.initial_guess, "ocp.initial_guess", ("auto", "line", "apf"))
        _boolean(self.banks, "ocp.banks")
        _number(self.t_f_guess, "ocp.t_f_guess", nonnegative=True)
        _number(self.t_f_max, "ocp.t_f_max", positive=True)
        _integer(self.max_iter, "ocp.max_iter", lo=1, hi=100000)
        _number(self.tol, "ocp.tol", positive=True, hi=1.0)

    @property
    def knowledge_scale(self) -> float:
        return _knows(self.knows_current, "ocp.knows_current")


@dataclass(frozen=True)
class ContinuousSettings:
    """Fields's continuous-control law (Section 3.5, all keys of ``[continuous]``).

    r'' = -H(phi) r' - kd (grad phi + r')   (Eq. 3.13), so the velocity potential
    phi_v = 1/2 |-grad phi - r'|^2 decays as exp(-2 kd t) (Eq. 3.11-3.14).  The
    position potential is the scenario's (its obstacles included) with a
    quadratic attractive term of matrix ``Q`` [1/s] (Listing B.3: I/2.5).
    ``current_knowledge`` is what the law assumes of the current (its time
    derivative along the path is compensated with the exact Jacobian); ``dt``
    [s] the control update; ``saturate`` clips the thrust to accel_max.
    """
    kd: float = 3.0
    Q: tuple = ((0.4, 0.0), (0.0, 0.4))
    dt: float = 0.1
    current_knowledge: Any = "full"
    saturate: bool = False

    def __post_init__(self):
        _number(self.kd, "continuous.kd", positive=True)
        _matrix2(self.Q, "continuous.Q")
        _number(self.dt, "continuous.dt", positive=True, hi=100.0)
        _knowledge(self.current_knowledge, "continuous.current_knowledge")
        _boolean(self.saturate, "continuous.saturate")

    @property
    def knowledge_scale(self) -> float:
        return _knowledge(self.current_knowledge, "continuous.current_knowledge")


@dataclass(frozen=True)
class HybridSettings:
    """The RH-APF hybrid (Chapter 4; all keys of ``[hybrid]``).

    Every ``step`` (delta) [s] a receding-horizon NLP over ``horizon`` (h) [s],
    in intervals of ``dt`` [s], is solved from the measured state and its first
    ``step`` seconds of control are applied; if it fails, exceeds ``max_iter`` or
    ``time_budget_s``, the APF's control is applied instead.  ``formulation``:
    "sound" bounds the thrust (acceleration) on a fixed horizon, with the
    cost-to-go phi_a + rho/2 |v - v_des|^2 at the horizon's end (v_des: the APF
    direction at a speed the vehicle can still brake from, ``brake_margin`` of its
    best deceleration); "thesis" is Listing B.8 (free step length, delta-v per
    step bounded by ``thesis_dv_max``, terminal constraint at the APF's
    intermediate goal).  ``current_knowledge`` is the planner's model of the
    current.  ``gain`` caps v_des at gain * |grad phi|.
    """
    horizon: float = 2.0
    step: float = 0.5
    dt: float = 0.25
    solver: str = "ipopt"
    max_iter: int = 100
    time_budget_s: float = 1.0
    formulation: str = "sound"
    current_knowledge: Any = "full"
    gain: float = 100.0
    brake_margin: float = 0.85
    velocity_weight: float = 1.0
    progress_weight: float = 0.0
    thesis_dv_max: float = 0.5

    def __post_init__(self):
        h = _number(self.horizon, "hybrid.horizon", positive=True, hi=1e4)
        d = _number(self.step, "hybrid.step", positive=True)
        dt = _number(self.dt, "hybrid.dt", positive=True)
        if d > h + 1e-12:
            raise ScenarioError(f"must not exceed hybrid.horizon ({h:g} s), got {d:g}", "hybrid.step")
        if dt > d + 1e-12:
            raise ScenarioError(f"must not exceed hybrid.step ({d:g} s), got {dt:g}", "hybrid.dt")
        if abs(round(h / dt) * dt - h) > 1e-9 or abs(round(d / dt) * dt - d) > 1e-9:
            raise ScenarioError("hybrid.horizon and hybrid.step must be whole multiples of hybrid.dt", "hybrid.dt")
        _choice(self.solver, "hybrid.solver", OCP_SOLVERS)
        _integer(self.max_iter, "hybrid.max_iter", lo=1, hi=100000)
        _number(self.time_budget_s, "hybrid.time_budget_s", positive=True)
        _choice(self.formulation, "hybrid.formulation", ("sound", "thesis"))
        _knowledge(self.current_knowledge, "hybrid.current_knowledge")
        _number(self.gain, "hybrid.gain", positive=True)
        _number(self.brake_margin, "hybrid.brake_margin", positive=True, hi=1.0)
        _number(self.velocity_weight, "hybrid.velocity_weight", nonnegative=True)
        _number(self.progress_weight, "hybrid.progress_weight", nonnegative=True)
        _number(self.thesis_dv_max, "hybrid.thesis_dv_max", positive=True)

    @property
    def knowledge_scale(self) -> float:
        return _knowledge(self.current_knowledge, "hybrid.current_knowledge")

    @property
    def nodes(self) -> int:
        return int(round(self.horizon / self.dt))

    @property
    def applied(self) -> int:
        return int(round(self.step / self.dt))


OCP_SOLVERS = ("ipopt", "fatrop", "sqpmethod")


def _integer(value, key, lo=None, hi=None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ScenarioError(f"expected a whole number, got {value!r}", key)
    if lo is not None and value < lo:
        raise ScenarioError(f"must be at least {lo}, got {value}", key)
    if hi is not None and value > hi:
        raise ScenarioError(f"must be at most {hi}, got {value}", key)
    return value


def _knows(value, key) -> float:
    """true/"full" -> 1, false/"none" -> 0, or a scale factor."""
    if isinstance(value, bool):
        return 1.0 if value else 0.0
    return _knowledge(value, key)


# ---------------------------------------------------------------- the scenario


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything that defines a guidance problem.

    ``current`` is a :mod:`apf_ocp.fields` field or a callable ``(x, y) -> (u, v)``
    of CasADi symbols; ``vehicle`` one of :mod:`apf_ocp.vehicles`; ``start`` and
    ``goal`` positions [m]; ``width`` [m] the stream width (banks at y = 0 and
    y = width; ``None`` for no banks, taken from a :class:`ParabolicStream` when
    not given); ``obstacles`` repulsive potentials; ``apf`` and ``mission`` settings.
    """
    name: str
    current: Any
    vehicle: Vehicle
    start: tuple
    goal: tuple
    wind: F.Wind | None = None
    obstacles: tuple = ()
    apf: APFSettings | None = None
    mission: Mission | None = None
    ocp: OCPSettings | None = None
    continuous: ContinuousSettings | None = None
    hybrid: HybridSettings | None = None
    width: float | None = None
    source: str = "<python>"

    def __post_init__(self):
        set_ = object.__setattr__
        try:
            _string(self.name, "name")
            current = self.current
            if not isinstance(current, F.Field):
                if not callable(current):
                    raise ScenarioError("must be a field from apf_ocp.fields or a callable (x, y) -> (u, v)",
                                        "current")
                current = F.UserField(current)
            set_(self, "current", current)
            if not isinstance(self.vehicle, Vehicle):
                raise ScenarioError("must be a vehicle from apf_ocp.vehicles", "vehicle")
            set_(self, "start", _vector2(self.start, "mission.start"))
            set_(self, "goal", _vector2(self.goal, "mission.goal"))
            if self.wind is not None and not isinstance(self.wind, F.Wind):
                raise ScenarioError("must be apf_ocp.fields.Wind or None", "wind")
            if self.wind is not None:
                _number(self.wind.speed, "wind.speed", nonnegative=True)
                _number(self.wind.direction_deg, "wind.direction_deg")
            if isinstance(self.vehicle, (Sailboat, KinematicSailboat)) and self.wind is None:
                raise ScenarioError("a sailboat needs a [wind] section", "wind")
            if isinstance(self.obstacles, P.Potential):
                set_(self, "obstacles", (self.obstacles,))
            if not isinstance(self.obstacles, (tuple, list)):
                raise ScenarioError("must be a tuple of repulsive potentials", "obstacles")
            set_(self, "obstacles", tuple(self.obstacles))
            for i, obstacle in enumerate(self.obstacles):
                if not isinstance(obstacle, tuple(P.REPULSIVE_TYPES.values())):
                    raise ScenarioError("must be a repulsive potential from apf_ocp.potentials", f"obstacles[{i}]")
            set_(self, "apf", self.apf if self.apf is not None else APFSettings())
            set_(self, "mission", self.mission if self.mission is not None else Mission())
            set_(self, "ocp", self.ocp if self.ocp is not None else OCPSettings())
            set_(self, "continuous", self.continuous if self.continuous is not None else ContinuousSettings())
            set_(self, "hybrid", self.hybrid if self.hybrid is not None else HybridSettings())
            if not isinstance(self.hybrid, HybridSettings):
                raise ScenarioError("must be apf_ocp.HybridSettings", "hybrid")
            if not isinstance(self.continuous, ContinuousSettings):
                raise ScenarioError("must be apf_ocp.ContinuousSettings", "continuous")
            if not isinstance(self.ocp, OCPSettings):
                raise ScenarioError("must be apf_ocp.OCPSettings", "ocp")
            if not isinstance(self.apf, APFSettings):
                raise ScenarioError("must be apf_ocp.APFSettings", "apf")
            if not isinstance(self.mission, Mission):
                raise ScenarioError("must be apf_ocp.Mission", "mission")
            width = self.width
            if width is None:
                width = _stream_width(current)
            if width is not None:
                width = _number(width, "stream.width", positive=True)
                for key, (_, y) in (("mission.start", self.start), ("mission.goal", self.goal)):
                    if not 0.0 <= y <= width:
                        raise ScenarioError(f"y = {y:g} is outside the stream (0 <= y <= {width:g})", key)
            set_(self, "width", width)
            if self.start == self.goal:
                raise ScenarioError("start and goal are the same point", "mission.goal")
            if self.mission.finish == "line" and self.start[1] == self.goal[1]:
                raise ScenarioError('finish = "line" needs the goal at another y than the start; '
                                    'use finish = "goal"', "mission.finish")
        except ScenarioError as err:
            raise err.located(self.source) from None

    # -- derived pieces
    def potential(self) -> P.PotentialSum:
        """The guidance potential: the attractive term plus the obstacles."""
        return P.PotentialSum((self.apf.attractive_potential(),) + self.obstacles)

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def _stream_width(current) -> float | None:
    if isinstance(current, F.ParabolicStream):
        return current.width
    if isinstance(current, F.SumField):
        for part in current.parts:
            w = _stream_width(part)
            if w is not None:
                return w
    return None


# ---------------------------------------------------------------- reading tables


class _Table:
    """Reads one TOML table, remembering which keys were used, so leftovers are
    reported as unknown with a "did you mean" hint."""

    def __init__(self, data, prefix: str, allowed: tuple):
        if not isinstance(data, dict):
            raise ScenarioError(f"expected a table, got {type(data).__name__}", prefix or None)
        self.data, self.prefix, self.allowed = data, prefix, allowed
        unknown = [k for k in data if k not in allowed]
        if unknown:
            key = unknown[0]
            hint = difflib.get_close_matches(key, allowed, n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else f"; known keys: {', '.join(allowed)}"
            raise ScenarioError(f"unknown key{extra}", self.key(key))

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def has(self, name: str) -> bool:
        return name in self.data

    def get(self, name, default=None, required=False):
        if name not in self.data:
            if required:
                raise ScenarioError("is required", self.key(name))
            return default
        return self.data[name]

    def table(self, name, allowed):
        return _Table(self.data.get(name, {}), self.key(name), allowed)


TOP_KEYS = ("name", "description", "stream", "wind", "vehicle", "mission", "obstacles", "apf", "ocp",
            "continuous", "hybrid")
HYBRID_KEYS = ("horizon", "step", "dt", "solver", "max_iter", "time_budget_s", "formulation",
               "current_knowledge", "gain", "brake_margin", "velocity_weight", "progress_weight", "thesis_dv_max")
CONTINUOUS_KEYS = ("kd", "Q", "dt", "current_knowledge", "saturate")
OCP_KEYS = ("nodes", "solver", "discretization", "substeps", "knows_current", "starts", "initial_guess",
            "banks", "t_f_guess", "t_f_max", "max_iter", "tol", "free_final_x")
STREAM_KEYS = ("profile", "width", "u_max", "u", "v", "u0", "rate", "sandbars")
SANDBAR_KEYS = ("xc", "yc", "sigma_x", "sigma_y", "u_max")
WIND_KEYS = ("speed", "direction_deg")
VEHICLE_KEYS = ("type", "accel_max", "drag_max", "sail_half_range_deg", "speed")
MISSION_KEYS = ("start", "goal", "start_velocity", "goal_velocity", "t_max", "finish",
                "finish_tol", "goal_tol", "speed_tol")
OBSTACLE_KEYS = ("type", "xc", "yc", "radius", "mu", "about_origin", "lambda", "N", "sigma", "eps")
APF_KEYS = ("attractive", "Q", "gain", "dt", "saturate", "threshold_deg", "current_knowledge",
            "gaussian_lambda", "gaussian_sigma", "harmonic_lambda", "harmonic_uniform_speed",
            "harmonic_uniform_angle_deg", "sail_solve", "use_drag", "stall_speed", "stall_window", "escape",
            "escape_speed")
PROFILES = ("parabolic", "uniform", "shear", "expression", "none")


def _read_current(t: _Table):
    width = t.get("width")
    if width is not None:
        width = _number(width, t.key("width"), positive=True)
    profile = _choice(t.get("profile", "parabolic" if width is not None else "none"),
                      t.key("profile"), PROFILES)
    if profile == "parabolic":
        if width is None:
            raise ScenarioError("is required for the parabolic profile", t.key("width"))
        base = F.ParabolicStream(width, _number(t.get("u_max", required=True), t.key("u_max"), nonnegative=True))
    elif profile == "uniform":
        base = F.Uniform(_number(t.get("u", 0.0), t.key("u")), _number(t.get("v", 0.0), t.key("v")))
    elif profile == "shear":
        base = F.LinearShear(_number(t.get("u0", 0.0), t.key("u0")), _number(t.get("rate", 0.0), t.key("rate")))
    elif profile == "expression":
        base = F.ExpressionField(_string(t.get("u", "0"), t.key("u")), _string(t.get("v", "0"), t.key("v")))
        # Parse now, so a bad expression is reported while reading the file.
        import casadi as ca
        base.velocity(ca.SX.sym("x"), ca.SX.sym("y"))
    else:
        base = F.Uniform(0.0, 0.0)
    # keys that only belong to other profiles are mistakes, not silently ignored
    used = {"parabolic": ("u_max",), "uniform": ("u", "v"), "shear": ("u0", "rate"),
            "expression": ("u", "v"), "none": ()}[profile]
    for k in ("u_max", "u", "v", "u0", "rate"):
        if t.has(k) and k not in used:
            raise ScenarioError(f"is not used by the {profile!r} profile", t.key(k))
    parts = [base]
    bars = t.get("sandbars", [])
    if not isinstance(bars, list):
        raise ScenarioError("expected an array of tables [[stream.sandbars]]", t.key("sandbars"))
    for i, bar in enumerate(bars):
        b = _Table(bar, f"{t.key('sandbars')}[{i}]", SANDBAR_KEYS)
        parts.append(F.Sandbar(
            xc=_number(b.get("xc", required=True), b.key("xc")),
            yc=_number(b.get("yc", required=True), b.key("yc")),
            sigma_x=_number(b.get("sigma_x", required=True), b.key("sigma_x"), positive=True),
            sigma_y=_number(b.get("sigma_y", required=True), b.key("sigma_y"), positive=True),
            u_max=_number(b.get("u_max", required=True), b.key("u_max"))))
    current = parts[0] if len(parts) == 1 else F.SumField(tuple(parts))
    return current, width


def _read_vehicle(t: _Table) -> Vehicle:
    kind = _choice(t.get("type", required=True), t.key("type"), tuple(VEHICLE_TYPES))
    own = {"motorboat": ("accel_max",), "sailboat": ("drag_max", "sail_half_range_deg"),
           "sailboat_kinematic": ("sail_half_range_deg",), "heading_boat": ("speed",)}[kind]
    for k in VEHICLE_KEYS[1:]:
        if t.has(k) and k not in own:
            raise ScenarioError(f"is not a setting of a {kind}", t.key(k))
    half = lambda: _number(t.get("sail_half_range_deg", 90.0), t.key("sail_half_range_deg"), positive=True, hi=180.0)
    if kind == "motorboat":
        return Motorboat(accel_max=_number(t.get("accel_max", INF), t.key("accel_max"), positive=True, allow_inf=True))
    if kind == "sailboat":
        return Sailboat(drag_max=_number(t.get("drag_max", 2.0), t.key("drag_max"), nonnegative=True),
                        sail_half_range_deg=half())
    if kind == "sailboat_kinematic":
        return KinematicSailboat(sail_half_range_deg=half())
    return HeadingBoat(speed=_number(t.get("speed", required=True), t.key("speed"), positive=True))


def _read_obstacles(items, apf_Q) -> tuple:
    if not isinstance(items, list):
        raise ScenarioError("expected an array of tables [[obstacles]]", "obstacles")
    out = []
    for i, item in enumerate(items):
        t = _Table(item, f"obstacles[{i}]", OBSTACLE_KEYS)
        kind = _choice(t.get("type", "ellipse"), t.key("type"), tuple(P.REPULSIVE_TYPES))
        own = {"ellipse": ("radius", "mu", "about_origin"), "exponential": ("lambda", "N", "sigma"),
               "inverse_distance": ("lambda", "eps")}[kind]
        for k in OBSTACLE_KEYS[3:]:
            if t.has(k) and k not in own:
                raise ScenarioError(f"is not a setting of a {kind} obstacle", t.key(k))
        xc = _number(t.get("xc", required=True), t.key("xc"))
        yc = _number(t.get("yc", required=True), t.key("yc"))
        if kind == "ellipse":
            radius = _number(t.get("radius", required=True), t.key("radius"), nonnegative=True)
            if radius == 0:  # the Listings switch an obstacle off with radius 0
                continue
            out.append(P.EllipseRepulsive(
                xc, yc, radius,
                mu=_number(t.get("mu", 0.2), t.key("mu"), nonnegative=True), Q=apf_Q,
                about_origin=_boolean(t.get("about_origin", False), t.key("about_origin"))))
        elif kind == "exponential":
            out.append(P.ExponentialRepulsive(
                xc, yc, lam=_number(t.get("lambda", 1.0), t.key("lambda"), nonnegative=True),
                N=_matrix2(t.get("N", 1.0), t.key("N")),
                sigma=_number(t.get("sigma", 100.0), t.key("sigma"), positive=True)))
        else:
            out.append(P.InverseDistanceRepulsive(
                xc, yc, lam=_number(t.get("lambda", 1.0), t.key("lambda"), nonnegative=True),
                eps=_number(t.get("eps", 0.0), t.key("eps"), nonnegative=True)))
    return tuple(out)


def _read_apf(t: _Table) -> APFSettings:
    defaults = APFSettings()
    kw = {}
    readers = {
        "attractive": lambda v, k: _choice(v, k, tuple(P.ATTRACTIVE_TYPES)),
        "Q": _matrix2, "gaussian_sigma": _vector2,
        "saturate": _boolean, "use_drag": _boolean, "escape": _boolean, "stall_window": _integer,
        "current_knowledge": lambda v, k: (_knowledge(v, k), v)[1],
        "sail_solve": lambda v, k: _choice(v, k, ("delta_v", "thesis")),
    }
    for name in APF_KEYS:
        if t.has(name):
            kw[name] = readers.get(name, lambda v, k: _number(v, k))(t.get(name), t.key(name))
    return replace(defaults, **kw)


def _read_ocp(t: _Table) -> OCPSettings:
    readers = {
        "nodes": _integer, "substeps": _integer, "starts": _integer, "max_iter": _integer,
        "solver": lambda v, k: _choice(v, k, OCP_SOLVERS),
        "discretization": lambda v, k: _choice(v, k, ("rk4", "thesis")),
        "initial_guess": lambda v, k: _choice(v, k, ("auto", "line", "apf")),
        "knows_current": lambda v, k: (_knows(v, k), v)[1],
        "banks": _boolean, "free_final_x": _boolean,
    }
    kw = {name: readers.get(name, lambda v, k: _number(v, k))(t.get(name), t.key(name))
          for name in OCP_KEYS if t.has(name)}
    return OCPSettings(**kw)


def _read_continuous(t: _Table) -> ContinuousSettings:
    readers = {"Q": _matrix2, "saturate": _boolean,
               "current_knowledge": lambda v, k: (_knowledge(v, k), v)[1]}
    kw = {name: readers.get(name, lambda v, k: _number(v, k))(t.get(name), t.key(name))
          for name in CONTINUOUS_KEYS if t.has(name)}
    return ContinuousSettings(**kw)


def _read_hybrid(t: _Table) -> HybridSettings:
    readers = {"max_iter": _integer, "solver": lambda v, k: _choice(v, k, OCP_SOLVERS),
               "formulation": lambda v, k: _choice(v, k, ("sound", "thesis")),
               "current_knowledge": lambda v, k: (_knowledge(v, k), v)[1]}
    kw = {name: readers.get(name, lambda v, k: _number(v, k))(t.get(name), t.key(name))
          for name in HYBRID_KEYS if t.has(name)}
    return HybridSettings(**kw)


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Build a validated :class:`Scenario` from a TOML-shaped dictionary."""
    try:
        top = _Table(data, "", TOP_KEYS)
        name = _string(top.get("name", os.path.splitext(os.path.basename(source))[0] or "scenario"), "name")
        if top.has("description"):
            _string(top.get("description"), "description")
        current, width = _read_current(top.table("stream", STREAM_KEYS))
        wind = None
        if top.has("wind"):
            w = top.table("wind", WIND_KEYS)
            wind = F.Wind(_number(w.get("speed", required=True), w.key("speed"), nonnegative=True),
                          _number(w.get("direction_deg", required=True), w.key("direction_deg")))
        vehicle = _read_vehicle(top.table("vehicle", VEHICLE_KEYS))
        m = top.table("mission", MISSION_KEYS)
        start = _vector2(m.get("start", required=True), m.key("start"))
        goal = _vector2(m.get("goal", required=True), m.key("goal"))
        mkw = {}
        for k in ("start_velocity", "goal_velocity"):
            if m.has(k):
                mkw[k] = _vector2(m.get(k), m.key(k))
        for k in ("t_max", "finish_tol", "goal_tol", "speed_tol"):
            if m.has(k):
                mkw[k] = _number(m.get(k), m.key(k), positive=True)
        if m.has("finish"):
            mkw["finish"] = _choice(m.get("finish"), m.key("finish"), ("line", "goal"))
        apf = _read_apf(top.table("apf", APF_KEYS))
        obstacles = _read_obstacles(top.get("obstacles", []), apf.Q)
        ocp = _read_ocp(top.table("ocp", OCP_KEYS))
        continuous = _read_continuous(top.table("continuous", CONTINUOUS_KEYS))
        hybrid = _read_hybrid(top.table("hybrid", HYBRID_KEYS))
        return Scenario(name=name, current=current, vehicle=vehicle, start=start, goal=goal, wind=wind,
                        obstacles=obstacles, apf=apf, mission=Mission(**mkw), ocp=ocp,
                        continuous=continuous, hybrid=hybrid, width=width, source=source)
    except ScenarioError as err:
        raise err.located(source) from None


# ---------------------------------------------------------------- files and overrides


def parse_override(text: str) -> tuple[str, Any]:
    """``"KEY=VALUE"`` -> (dotted key, value); VALUE is read as a TOML value
    (number, boolean, string, array), falling back to a bare string."""
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError(f"expected KEY=VALUE, got {text!r}", source="--set")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"bad key in {text!r}", source="--set")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def apply_overrides(data: dict, overrides) -> dict:
    """Apply dotted-key overrides to a TOML-shaped dict (a copy); values are
    validated later with the rest of the scenario.  ``overrides`` is a mapping
    or a list of ``"KEY=VALUE"`` strings."""
    import copy
    data = copy.deepcopy(data)
    items = overrides.items() if isinstance(overrides, dict) else (parse_override(o) for o in overrides)
    for key, value in items:
        parts = key.split(".")
        node = data
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ScenarioError(f"{'.'.join(parts[:depth + 1])} is not a table", key, "--set")
            node = child
        node[parts[-1]] = value
    return data


def read_toml(path) -> dict:
    """The raw table of a scenario file, with clear errors for missing or malformed files."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError("no such file", source=path) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, not a scenario file", source=path) from None
    except PermissionError:
        raise ScenarioError("permission denied", source=path) from None
    except UnicodeDecodeError:
        raise ScenarioError("not a text (UTF-8) file", source=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"TOML syntax error: {exc}", source=path) from None


def load_scenario(path, overrides=None) -> Scenario:
    """Read and validate a scenario file; ``overrides`` are dotted ``KEY=VALUE``
    strings or a ``{key: value}`` mapping, checked like the file itself."""
    data = read_toml(path)
    if overrides:
        try:
            data = apply_overrides(data, overrides)
        except ScenarioError as err:
            raise err.located(os.fspath(path)) from None
    return scenario_from_dict(data, source=os.fspath(path))
