"""What the chapters' studies share: the thesis's scenario files and the crossing's geometry."""
from __future__ import annotations

import math

from ..api import solve as solve_once
from ..resources import thesis_file
from ..sim.results import finished
from ..scenario.scenario_file import load_scenario

#: the thesis's two scenario files (problems/thesis/)
SAILBOAT = "sailboat_table_3_1.toml"
MOTORBOAT = "motorboat.toml"


def thesis_scenario(name: str, overrides=()):
    """One of the thesis's scenario files, loaded with ``--set``-style overrides."""
    return load_scenario(thesis_file(name), list(overrides))


def solve(scenario, method, **options):
    """``apf_ocp.solve``, with Ctrl-C raised as KeyboardInterrupt: a run that Ctrl-C
    stopped is no row of a table."""
    return finished(solve_once(scenario, method, **options))


def say(log, message: str) -> None:
    if log:
        log(message)


def crossing_distance(scenario) -> float:
    """|AB| [m], the straight line from start to goal."""
    return math.hypot(scenario.goal[0] - scenario.start[0], scenario.goal[1] - scenario.start[1])


def rest_to_rest_time(scenario) -> float:
    """The least time [s] a vehicle of acceleration at most accel_max needs to go
    |AB| from rest to rest with no current: 2 sqrt(d / a)."""
    return 2.0 * math.sqrt(crossing_distance(scenario) / scenario.vehicle.accel_max)


def sandbars(scenario) -> list:
    """The sandbars of a stream (the parts of the current after the stream itself)."""
    return list(getattr(scenario.current, "parts", (scenario.current,))[1:])
