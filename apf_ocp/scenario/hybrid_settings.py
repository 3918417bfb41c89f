"""The RH-APF hybrid's settings (``[hybrid]``): :class:`HybridSettings`, the one validator of its
fields (see :mod:`apf_ocp.scenario.settings` for the others and the shared helpers)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..checks import choice, integer, knowledge, number
from ..errors import ScenarioError
from .settings import BACKENDS, OCP_SOLVERS, knowledge_setting, store

#: the RH NLP's cost-to-go (hybrid.terminal)
TERMINALS = ("apf", "time_to_go")
FORMULATIONS = ("sound", "thesis")
#: sqpmethod's QP solvers that generate C: qrqp (self-contained), daqp and osqp (static libraries)
QPSOLS = ("qrqp", "daqp", "osqp")
SCHEMES = ("full", "rti")

#: the smallest hybrid.rate_limit other than 0 (off) [1/s]
MIN_RATE_LIMIT = 0.1
#: the most intervals of the hybrid's receding-horizon NLP (hybrid.horizon / hybrid.dt)
MAX_RH_NODES = 2000


@dataclass(frozen=True)
class HybridSettings:
    """The RH-APF hybrid (Chapter 4; all keys of ``[hybrid]``).

    Every ``step`` (delta) [s] a receding-horizon NLP over ``horizon`` (h) [s],
    in intervals of ``dt`` [s], is solved from the measured state and its first
    ``step`` seconds of control are applied; if it fails, exceeds ``max_iter`` or
    ``time_budget_s``, the APF's control is applied instead.  ``formulation``:
    "sound" bounds the thrust (acceleration) on a fixed horizon; "thesis" is Listing B.8 (free step
    length, delta-v per step bounded by ``thesis_dv_max``, terminal constraint at the APF's
    intermediate goal, a cold IPOPT solve every update: ``terminal``, ``scheme`` and ``rate_limit``
    are the sound formulation's and it ignores them).  ``current_knowledge`` is the planner's model
    of the current.  ``terminal`` (the sound formulation's cost-to-go at the horizon's end):
    "time_to_go" (the default) is the time still needed after the horizon, from the time-to-go field
    and the state's velocity, with terminal constraints that the vehicle can still stop before the
    goal and the banks, and a minimum-time capture OCP to the goal at rest as the end game
    (guidance/terminal.py, capture.py, docs/time_to_go.md); "apf" is the thesis's Chapter 4 cost-to-go
    phi_a + rho/2 |v - v_des|^2 (v_des: the APF direction at a speed the vehicle can still brake
    from, ``brake_margin`` of its best deceleration, capped at ``gain`` |grad phi|; ``velocity_weight``
    rho).  ``scheme`` "rti" (the default) takes one SQP step per warm update on a structure-exploiting
    QP, the full solve its fallback (guidance/rti.py); "full" solves every update.  ``rate_limit``
    [1/s] bounds how fast the planned control may change: |u_k - u_{k-1}| <= rate_limit r dt, r the
    control set's radius (accel_max; the sailboat's push disk), u_{-1} the control applied last (a
    full reversal takes 2 / rate_limit s); 0 is off.  ``qpsol`` is sqpmethod's QP solver;
    ``backend = "c"`` runs the RH update as generated C (docs/codegen.md), which needs ``solver``
    fatrop or sqpmethod.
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
    qpsol: str = "qrqp"
    backend: str = "casadi"
    terminal: str = "time_to_go"
    scheme: str = "rti"
    rate_limit: float = 3.0

    def __post_init__(self):
        store(self, qpsol=choice(self.qpsol, "hybrid.qpsol", QPSOLS),
               backend=choice(self.backend, "hybrid.backend", BACKENDS),
               terminal=choice(self.terminal, "hybrid.terminal", TERMINALS),
               scheme=choice(self.scheme, "hybrid.scheme", SCHEMES))
        store(self,
               horizon=number(self.horizon, "hybrid.horizon", positive=True, hi=1e4),
               step=number(self.step, "hybrid.step", positive=True),
               dt=number(self.dt, "hybrid.dt", positive=True),
               solver=choice(self.solver, "hybrid.solver", OCP_SOLVERS),
               max_iter=integer(self.max_iter, "hybrid.max_iter", lo=1, hi=100000),
               time_budget_s=number(self.time_budget_s, "hybrid.time_budget_s", positive=True),
               formulation=choice(self.formulation, "hybrid.formulation", FORMULATIONS),
               current_knowledge=knowledge_setting(self.current_knowledge, "hybrid.current_knowledge"),
               gain=number(self.gain, "hybrid.gain", positive=True),
               brake_margin=number(self.brake_margin, "hybrid.brake_margin", positive=True, hi=1.0),
               velocity_weight=number(self.velocity_weight, "hybrid.velocity_weight", nonnegative=True),
               progress_weight=number(self.progress_weight, "hybrid.progress_weight", nonnegative=True),
               thesis_dv_max=number(self.thesis_dv_max, "hybrid.thesis_dv_max", positive=True),
               rate_limit=number(self.rate_limit, "hybrid.rate_limit", nonnegative=True, hi=1e6))
        if 0 < self.rate_limit < MIN_RATE_LIMIT:  # it would freeze the control at its first value
            raise ScenarioError(f"must be 0 (off) or at least {MIN_RATE_LIMIT:g} /s (a full reversal in "
                                f"{2 / MIN_RATE_LIMIT:g} s), got {self.rate_limit:g}", "hybrid.rate_limit")
        h, d, dt = self.horizon, self.step, self.dt
        if d > h + 1e-12:
            raise ScenarioError(f"must not exceed hybrid.horizon ({h:g} s), got {d:g}", "hybrid.step")
        if dt > d + 1e-12:
            raise ScenarioError(f"must not exceed hybrid.step ({d:g} s), got {dt:g}", "hybrid.dt")
        if h / dt > MAX_RH_NODES:  # before rounding: h / dt may overflow
            raise ScenarioError(f"hybrid.horizon / hybrid.dt = {h:g} / {dt:g} = {h / dt:.6g} RH intervals is more "
                                f"than the limit of {MAX_RH_NODES}", "hybrid.horizon")
        if abs(round(h / dt) * dt - h) > 1e-9 or abs(round(d / dt) * dt - d) > 1e-9:
            raise ScenarioError("hybrid.horizon and hybrid.step must be whole multiples of hybrid.dt", "hybrid.dt")
        if round(h / dt) > MAX_RH_NODES:  # the RH NLP would take minutes to build and each replan to solve
            raise ScenarioError(f"hybrid.horizon / hybrid.dt = {h:g} / {dt:g} = {round(h / dt)} RH intervals is "
                                f"more than the limit of {MAX_RH_NODES}; shorten hybrid.horizon or lengthen "
                                "hybrid.dt", "hybrid.horizon")

    @property
    def knowledge_scale(self) -> float:
        return knowledge(self.current_knowledge, "hybrid.current_knowledge")

    @property
    def nodes(self) -> int:
        return int(round(self.horizon / self.dt))

    @property
    def applied(self) -> int:
        return int(round(self.step / self.dt))
