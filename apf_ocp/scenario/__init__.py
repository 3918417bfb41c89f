"""A whole problem as data: the settings dataclasses, the frozen :class:`Scenario`, and the
readers of scenario and stream files (TOML keys to dataclasses, ``--set`` overrides).

Layer 3: imports the foundation, ``world`` and ``time_to_go`` (the time-to-go attractive
potential).
"""
from .scenario import Scenario
from .scenario_file import load_scenario, scenario_from_dict

__all__ = ["Scenario", "load_scenario", "scenario_from_dict"]
