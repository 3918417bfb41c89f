"""Settings of a scenario: the mission and each method's tables (``[mission]``,
``[apf]``, ``[ocp]``, ``[continuous]``, ``[time_to_go]``; ``[hybrid]`` is in
:mod:`apf_ocp.scenario.hybrid_settings`).

Each dataclass is the one validator of its fields: ``__post_init__`` checks every
field and stores the cleaned value (a matrix as a tuple of tuples of floats, a
whole float as an int where a count is asked for, ...), so a Python user and a
scenario file (:mod:`apf_ocp.scenario.scenario_file`, which passes the file's values
straight in) get the same checks and the same errors, named by the dotted key.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..world import potentials as P
from ..checks import boolean, choice, integer, knowledge, knows, matrix2, number, vector2
from ..errors import ScenarioError

# ---------------------------------------------------------------- choices

FINISHES = ("line", "goal")
ATTRACTIVES = tuple(P.ATTRACTIVE_TYPES)
SAIL_SOLVES = ("delta_v", "thesis")
OCP_SOLVERS = ("ipopt", "fatrop", "sqpmethod")
DISCRETIZATIONS = ("rk4", "thesis")
INITIAL_GUESSES = ("auto", "line", "apf", "time_to_go")
#: how a law's Functions run: CasADi's virtual machine, or generated C loaded back (apf_ocp.codegen)
BACKENDS = ("casadi", "c")
#: the most RK4 steps in the OCP's NLP (ocp.nodes * ocp.substeps): 5000 build in about 10 s
MAX_OCP_STEPS = 20000
#: the most OCP intervals (ocp.nodes): at 2000 the sailboat's and the island OCP's NLPs take 27 s each
#: to build here (2 cores; a solve builds up to two), the motorboat's 4 s
MAX_OCP_NODES = 2000


def toml_keys(cls) -> tuple:
    """The keys of a dataclass's table in a scenario file: its field names, in order."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.init)


def store(obj, **cleaned) -> None:
    """Store cleaned values on a frozen dataclass (checked in keyword order)."""
    for name, value in cleaned.items():
        object.__setattr__(obj, name, value)


def knowledge_setting(value, key, *, flags=False):
    """A knowledge of the current, checked and stored as given: "full"/"none"
    (with ``flags`` also true/false) or a scale factor."""
    (knows if flags else knowledge)(value, key)
    return value


# ---------------------------------------------------------------- settings


@dataclass(frozen=True)
class Mission:
    """Boundary conditions and when a run ends.

    ``finish = "line"`` ends a run when the vehicle reaches the goal's y (the far
    bank in the thesis), within ``finish_tol`` [m]; ``"goal"`` when it is within
    ``goal_tol`` [m] of the goal at a speed below ``speed_tol`` [m/s].  A run also
    ends at ``t_max`` [s], and as ``diverged`` when its ground speed passes
    ``max_speed`` [m/s] (a sanity bound: no boat here goes that fast).  A run has
    converged when its final position is within ``goal_tol`` and its ground velocity
    within ``speed_tol`` of ``goal_velocity`` (a ground velocity [m/s]), for every method:
    the OCP's plan is judged so once re-simulated on the true plant.  The planners (the
    OCP, the hybrid's NLPs) keep ``island_margin`` [m] from every island's shore.
    """
    start_velocity: tuple = (0.0, 0.0)
    goal_velocity: tuple = (0.0, 0.0)
    t_max: float = 300.0
    finish: str = "line"
    finish_tol: float = 0.1
    goal_tol: float = 1.0
    speed_tol: float = 0.5
    max_speed: float = 1000.0
    island_margin: float = 0.25

    def __post_init__(self):
        store(self,
               start_velocity=vector2(self.start_velocity, "mission.start_velocity"),
               goal_velocity=vector2(self.goal_velocity, "mission.goal_velocity"),
               t_max=number(self.t_max, "mission.t_max", positive=True),
               finish=choice(self.finish, "mission.finish", FINISHES),
               finish_tol=number(self.finish_tol, "mission.finish_tol", positive=True),
               goal_tol=number(self.goal_tol, "mission.goal_tol", positive=True),
               speed_tol=number(self.speed_tol, "mission.speed_tol", positive=True),
               max_speed=number(self.max_speed, "mission.max_speed", positive=True),
               island_margin=number(self.island_margin, "mission.island_margin", nonnegative=True))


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
    Islands: each adds the repulsion 1/2 w g rho (rho/d - 1)^2 within ``island_range``
    rho [m] of its shore (d the distance from the shore, g the attractive
    potential's gradient at the island's centre, w = ``island_weight``; 0 turns it
    off): at d = rho/2 it pushes 4 w times as hard as the goal pulls there.  The
    continuous law and the hybrid's cost-to-go use the same potential.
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
    backend: str = "casadi"
    island_weight: float = 1.0
    island_range: float = 30.0

    def __post_init__(self):
        store(self, backend=choice(self.backend, "apf.backend", BACKENDS))
        store(self,
               attractive=choice(self.attractive, "apf.attractive", ATTRACTIVES),
               Q=matrix2(self.Q, "apf.Q"),
               gain=number(self.gain, "apf.gain", positive=True),
               dt=number(self.dt, "apf.dt", positive=True, hi=100.0),
               saturate=boolean(self.saturate, "apf.saturate"),
               threshold_deg=number(self.threshold_deg, "apf.threshold_deg", nonnegative=True, hi=180.0),
               current_knowledge=knowledge_setting(self.current_knowledge, "apf.current_knowledge"),
               gaussian_lambda=number(self.gaussian_lambda, "apf.gaussian_lambda", positive=True))
        sx, sy = vector2(self.gaussian_sigma, "apf.gaussian_sigma")
        store(self,
               gaussian_sigma=(number(sx, "apf.gaussian_sigma[0]", positive=True),
                               number(sy, "apf.gaussian_sigma[1]", positive=True)),
               harmonic_lambda=number(self.harmonic_lambda, "apf.harmonic_lambda", positive=True),
               harmonic_uniform_speed=number(self.harmonic_uniform_speed, "apf.harmonic_uniform_speed"),
               harmonic_uniform_angle_deg=number(self.harmonic_uniform_angle_deg,
                                                 "apf.harmonic_uniform_angle_deg"),
               sail_solve=choice(self.sail_solve, "apf.sail_solve", SAIL_SOLVES),
               use_drag=boolean(self.use_drag, "apf.use_drag"),
               stall_speed=number(self.stall_speed, "apf.stall_speed", nonnegative=True),
               stall_window=integer(self.stall_window, "apf.stall_window", lo=2, hi=100000),
               escape=boolean(self.escape, "apf.escape"),
               escape_speed=number(self.escape_speed, "apf.escape_speed", positive=True),
               island_weight=number(self.island_weight, "apf.island_weight", nonnegative=True),
               island_range=number(self.island_range, "apf.island_range", positive=True))

    @property
    def knowledge_scale(self) -> float:
        return knowledge(self.current_knowledge, "apf.current_knowledge")

    def attractive_potential(self) -> P.Potential:
        if self.attractive == "quadratic":
            return P.QuadraticAttractive(Q=self.Q)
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
    scale factor.  ``starts``: initial guesses tried at most (1 = the default guess
    only); the best local optimum is returned.  The convexified problem's search stops
    early when two of its starts reach the same t_f (to 1e-6): it has few local optima.  ``banks`` keeps 0 <= y <= width.
    ``t_f_max`` [s] bounds the final time (Listing B.4 uses 200).
    ``free_final_x`` leaves the final x free (Section 3.3's trajectory matching).
    ``transcription``: "SX" inlines every interval (the fastest solves in Python),
    "MX" calls one mapped stage Function (builds about 3x faster, solves about 1.7x
    slower per iteration; the better choice for one solve in a fresh process).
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
    transcription: str = "SX"

    def __post_init__(self):
        store(self, transcription=choice(self.transcription, "ocp.transcription", ("SX", "MX")))
        store(self,
               nodes=integer(self.nodes, "ocp.nodes", lo=2),
               solver=choice(self.solver, "ocp.solver", OCP_SOLVERS),
               discretization=choice(self.discretization, "ocp.discretization", DISCRETIZATIONS),
               substeps=integer(self.substeps, "ocp.substeps", lo=1, hi=100),
               knows_current=knowledge_setting(self.knows_current, "ocp.knows_current", flags=True),
               starts=integer(self.starts, "ocp.starts", lo=1, hi=64),
               initial_guess=choice(self.initial_guess, "ocp.initial_guess", INITIAL_GUESSES),
               banks=boolean(self.banks, "ocp.banks"),
               t_f_guess=number(self.t_f_guess, "ocp.t_f_guess", nonnegative=True),
               t_f_max=number(self.t_f_max, "ocp.t_f_max", positive=True, lo=1e-3),  # t_f >= 1e-3 in the NLP
               max_iter=integer(self.max_iter, "ocp.max_iter", lo=1, hi=100000),
               tol=number(self.tol, "ocp.tol", positive=True, hi=1.0),
               free_final_x=boolean(self.free_final_x, "ocp.free_final_x"))
        if self.nodes > MAX_OCP_NODES:  # each interval adds to every NLP the solve builds: minutes, no result
            raise ScenarioError(f"{self.nodes} intervals is more than the limit of {MAX_OCP_NODES} OCP nodes (at "
                                f"{MAX_OCP_NODES} a build takes up to a minute); use ocp.substeps for a finer "
                                "integration", "ocp.nodes")
        steps = self.nodes * self.substeps
        if steps > MAX_OCP_STEPS:  # the NLP's graph would take minutes and gigabytes to build
            raise ScenarioError(f"ocp.nodes * ocp.substeps = {self.nodes} * {self.substeps} = {steps} RK4 steps "
                                f"is more than the limit of {MAX_OCP_STEPS}; lower ocp.substeps or ocp.nodes",
                                "ocp.substeps")

    @property
    def knowledge_scale(self) -> float:
        return knows(self.knows_current, "ocp.knows_current")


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
    backend: str = "casadi"

    def __post_init__(self):
        store(self, backend=choice(self.backend, "continuous.backend", BACKENDS))
        store(self,
               kd=number(self.kd, "continuous.kd", positive=True),
               Q=matrix2(self.Q, "continuous.Q"),
               dt=number(self.dt, "continuous.dt", positive=True, hi=100.0),
               current_knowledge=knowledge_setting(self.current_knowledge, "continuous.current_knowledge"),
               saturate=boolean(self.saturate, "continuous.saturate"))

    @property
    def knowledge_scale(self) -> float:
        return knowledge(self.current_knowledge, "continuous.current_knowledge")


@dataclass(frozen=True)
class TimeToGoSettings:
    """The time-to-go field's grid (all keys of ``[time_to_go]``; docs/time_to_go.md).

    ``resolution`` [m] is the cell size; 0 (the default) chooses it: the longer side of
    the field's box over 200, made finer where the water is narrow, so that the narrowest
    gap (between the banks, between an island and a bank or another island) spans at least
    ``cells_across`` cells.  ``max_cells`` caps the grid's nodes (the HJB solve takes
    about 0.2 ms and 3 kB a node here: 100,000 nodes, 20 s and 300 MB): a ``resolution``
    that needs more is bad input, and a chosen one is coarsened to the cap, with a warning.
    """
    resolution: float = 0.0
    cells_across: int = 8
    max_cells: int = 100_000

    def __post_init__(self):
        store(self,
               resolution=number(self.resolution, "time_to_go.resolution", nonnegative=True),
               cells_across=integer(self.cells_across, "time_to_go.cells_across", lo=1, hi=1000),
               max_cells=integer(self.max_cells, "time_to_go.max_cells", lo=16, hi=100_000_000))
