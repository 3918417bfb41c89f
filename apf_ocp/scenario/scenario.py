"""The scenario: what is simulated (current, wind, vehicle, mission, obstacles, settings).

A :class:`Scenario` is built in Python or read from a TOML file by
:func:`apf_ocp.scenario.scenario_file.load_scenario`.  Both paths go through the same
checks; every problem is a :class:`~apf_ocp.errors.ScenarioError` naming the
source, the dotted key and what is wrong.  The settings tables are the
dataclasses of :mod:`apf_ocp.scenario.settings`; the file format is documented in
docs/scenarios.md.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from ..world import fields as F
from ..world import potentials as P
from ..checks import number, string, vector2
from ..errors import ScenarioError
from ..world.gridded import grid_fields
from ..zermelo.field import cached_time_to_go
from .hybrid_settings import HybridSettings
from .settings import APFSettings, ContinuousSettings, Mission, OCPSettings, TimeToGoSettings
from ..world.islands import Island, check_outside
from ..world.vehicles import KinematicSailboat, Sailboat, Vehicle


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything that defines a guidance problem.

    ``current`` is a :mod:`apf_ocp.world.fields` field (analytic, or gridded data: a
    :class:`~apf_ocp.world.gridded.GridField`) or a callable ``(x, y) -> (u, v)`` or
    ``(x, y, t) -> (u, v)`` of CasADi symbols; ``planner_current``, when given, is
    what the guidance believes instead (a forecast: another field or callable; the
    methods' ``current_knowledge`` scales it); ``vehicle`` one of :mod:`apf_ocp.world.vehicles`; ``start`` and
    ``goal`` positions [m]; ``width`` [m] the stream width (banks at y = 0 and
    y = width; ``None`` for no banks, taken from a :class:`ParabolicStream` when
    not given); ``obstacles`` guidance-only repulsive potentials; ``islands``
    solid :class:`~apf_ocp.world.islands.Island` obstacles of the world; ``apf``,
    ``mission``, ``ocp``, ``continuous``, ``hybrid`` and ``time_to_go`` settings.
    """
    name: str
    current: Any
    vehicle: Vehicle
    start: tuple
    goal: tuple
    wind: F.Wind | None = None
    obstacles: tuple = ()
    islands: tuple = ()
    apf: APFSettings | None = None
    mission: Mission | None = None
    ocp: OCPSettings | None = None
    continuous: ContinuousSettings | None = None
    hybrid: HybridSettings | None = None
    width: float | None = None
    planner_current: Any = None
    time_to_go: TimeToGoSettings | None = None
    source: str = "<python>"

    def __post_init__(self):
        set_ = object.__setattr__
        try:
            string(self.name, "name")
            current = _as_field(self.current, "current")
            set_(self, "current", current)
            if self.planner_current is not None:
                set_(self, "planner_current", _as_field(self.planner_current, "planner.stream"))
            if not isinstance(self.vehicle, Vehicle):
                raise ScenarioError("must be a vehicle from apf_ocp.world.vehicles", "vehicle")
            set_(self, "start", vector2(self.start, "mission.start"))
            set_(self, "goal", vector2(self.goal, "mission.goal"))
            if self.wind is not None and not isinstance(self.wind, F.Wind):
                raise ScenarioError("must be apf_ocp.world.fields.Wind or None", "wind")
            if self.wind is not None:
                number(self.wind.speed, "wind.speed", nonnegative=True)
                number(self.wind.direction_deg, "wind.direction_deg")
            if isinstance(self.vehicle, (Sailboat, KinematicSailboat)) and self.wind is None:
                raise ScenarioError("a sailboat needs a [wind] section", "wind")
            if isinstance(self.obstacles, P.Potential):
                set_(self, "obstacles", (self.obstacles,))
            if not isinstance(self.obstacles, (tuple, list)):
                raise ScenarioError("must be a tuple of repulsive potentials", "obstacles")
            set_(self, "obstacles", tuple(self.obstacles))
            for i, obstacle in enumerate(self.obstacles):
                if not isinstance(obstacle, tuple(P.REPULSIVE_TYPES.values())):
                    raise ScenarioError("must be a repulsive potential from apf_ocp.world.potentials", f"obstacles[{i}]")
            if isinstance(self.islands, Island):
                set_(self, "islands", (self.islands,))
            if not isinstance(self.islands, (tuple, list)):
                raise ScenarioError("must be a tuple of apf_ocp.Island", "islands")
            set_(self, "islands", tuple(self.islands))
            for i, island in enumerate(self.islands):
                if not isinstance(island, Island):
                    raise ScenarioError("must be an apf_ocp.Island", f"islands[{i}]")
            check_outside(self.islands, self.start, "mission.start")
            check_outside(self.islands, self.goal, "mission.goal")
            set_(self, "apf", self.apf if self.apf is not None else APFSettings())
            set_(self, "mission", self.mission if self.mission is not None else Mission())
            set_(self, "ocp", self.ocp if self.ocp is not None else OCPSettings())
            set_(self, "continuous", self.continuous if self.continuous is not None else ContinuousSettings())
            set_(self, "hybrid", self.hybrid if self.hybrid is not None else HybridSettings())
            set_(self, "time_to_go", self.time_to_go if self.time_to_go is not None else TimeToGoSettings())
            if not isinstance(self.time_to_go, TimeToGoSettings):
                raise ScenarioError("must be apf_ocp.TimeToGoSettings", "time_to_go")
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
                width = number(width, "stream.width", positive=True)
                for key, (_, y) in (("mission.start", self.start), ("mission.goal", self.goal)):
                    if not 0.0 <= y <= width:
                        raise ScenarioError(f"y = {y:g} is outside the stream (0 <= y <= {width:g})", key)
            set_(self, "width", width)
            self._check_grids()
            if self.start == self.goal:
                raise ScenarioError("start and goal are the same point", "mission.goal")
            if self.mission.finish == "line" and self.start[1] == self.goal[1]:
                raise ScenarioError('finish = "line" needs the goal at another y than the start; '
                                    'use finish = "goal"', "mission.finish")
        except ScenarioError as err:
            raise err.located(self.source) from None

    def _check_grids(self):
        """The start and the goal lie on every gridded field (where the field stops at its
        border), and the mission's t = 0 within its time span."""
        wind_field = self.wind.field if self.wind is not None else None
        for label, field_ in (("", self.current), ("the wind's ", wind_field), ("the planner's ", self.planner_current)):
            for grid in grid_fields(field_) if field_ is not None else ():
                if grid.time is not None and not grid.time[0] <= 0.0 <= grid.time[-1]:
                    raise ScenarioError(f"the mission starts at t = 0, outside {label}data's time span "
                                        f"[{grid.time[0]:g}, {grid.time[-1]:g}] s ({grid.label})",
                                        grid.key.rsplit(".", 1)[0] + ".time_offset")
                if grid.outside != "stop":
                    continue
                for key, point in (("mission.start", self.start), ("mission.goal", self.goal)):
                    if grid.outside_of(point[0], point[1], 0.0):
                        raise ScenarioError(f"({point[0]:g}, {point[1]:g}) is outside {label}gridded data "
                                            f"{grid.label}: {grid.describe_extent()} (or set "
                                            f"{grid.key.rsplit('.', 1)[0]}.outside = \"clamp\")", key)

    # -- derived pieces
    def potential(self) -> P.PotentialSum:
        """The guidance potential: the attractive term, the obstacles and a repulsion
        from each island (``apf.island_weight``, ``apf.island_range``).  With
        ``apf.attractive = "time_to_go"`` it is the time-to-go field alone: the obstacles
        are its running cost and the islands its walls (:func:`apf_ocp.time_to_go.time_to_go`)."""
        if self.apf.attractive == "time_to_go":
            ttg = cached_time_to_go(self, knowledge_scale=self.apf.knowledge_scale)
            q = float(np.trace(np.asarray(P._as_matrix(self.apf.Q)))) / 2.0
            return P.PotentialSum((P.TimeToGoAttractive(ttg.at(), ttg.speed, q),))
        attractive = self.apf.attractive_potential()
        return P.PotentialSum((attractive,) + self.obstacles + self._island_terms(attractive))

    def _island_terms(self, attractive) -> tuple:
        if not self.islands or self.apf.island_weight == 0:
            return ()
        r = ca.SX.sym("r", 2)
        grad = ca.Function("grad", [r], [ca.gradient(attractive.value(r, ca.DM(self.goal)), r)])
        return tuple(P.IslandRepulsive(island, self.apf.island_weight, self.apf.island_range,
                                       float(ca.norm_2(grad(ca.DM(island.center)))))
                     for island in self.islands)

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def _as_field(value, key):
    if isinstance(value, F.Field):
        return value
    if not callable(value):
        raise ScenarioError("must be a field from apf_ocp.world.fields or a callable (x, y[, t]) -> (u, v)", key)
    return F.UserField(value)


def _stream_width(current) -> float | None:
    if isinstance(current, F.ParabolicStream):
        return current.width
    if isinstance(current, F.SumField):
        for part in current.parts:
            w = _stream_width(part)
            if w is not None:
                return w
    return None
