"""apf-ocp: guidance and optimal control of vehicles in external flow fields.

Dynamics and potentials are written once as CasADi expressions
(:mod:`apf_ocp.fields`, :mod:`apf_ocp.vehicles`, :mod:`apf_ocp.potentials`),
compiled once per scenario (:func:`compile_model`) and shared by every method.
"""
from .api import METHODS, solve
from .errors import ScenarioError
from .islands import Island
from .fields import (ExpressionField, LinearShear, ParabolicStream, Sandbar, SumField, Uniform,
                     UserField, Wind)
from .model import Model, compile_model
from .results import Compute, Result
from .scenario import Scenario
from .scenario_file import load_scenario, scenario_from_dict
from .settings import APFSettings, ContinuousSettings, HybridSettings, Mission, OCPSettings, TimeToGoSettings
from .gridded import GridField, read_grid
from .time_to_go import TimeToGo, time_to_go  # the function: apf_ocp.time_to_go(scenario)
from . import vehicles, potentials, fields, plots

from .version import __version__  # noqa: E402
__all__ = ["solve", "METHODS", "ScenarioError", "Scenario", "Island", "APFSettings", "Mission", "OCPSettings", "ContinuousSettings", "HybridSettings", "TimeToGoSettings", "load_scenario",
           "scenario_from_dict", "compile_model", "Model", "Result", "Compute", "ParabolicStream",
           "Sandbar", "Uniform", "LinearShear", "ExpressionField", "UserField", "SumField", "Wind",
           "GridField", "read_grid", "TimeToGo", "time_to_go", "vehicles", "potentials", "fields", "plots"]
