"""A whole problem as data: the settings dataclasses, the frozen :class:`Scenario`, and the
readers of scenario and stream files (TOML keys to dataclasses, ``--set`` overrides).

Imports the foundation, ``world`` and ``zermelo`` (the time-to-go attractive
potential).
"""
from .scenario import Scenario
from .scenario_file import load_scenario, scenario_from_dict

__all__ = ["Scenario", "load_scenario", "scenario_from_dict"]
