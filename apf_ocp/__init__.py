"""apf-ocp: guidance and optimal control of vehicles in external flow fields.

Dynamics and potentials are written once as CasADi expressions
(:mod:`apf_ocp.world.fields`, :mod:`apf_ocp.world.vehicles`, :mod:`apf_ocp.world.potentials`),
compiled once per scenario (:func:`compile_model`) and shared by every method.  The
subpackages and their layer order are in docs/architecture.md.
"""
import sys as _sys

from .api import METHODS, solve
from .errors import ScenarioError
from .world.islands import Island
from .world.fields import (ExpressionField, LinearShear, ParabolicStream, Sandbar, SumField, Uniform,
                           UserField, Wind)
from .model.model import Model, compile_model
from .sim.results import Compute, Result
from .scenario.scenario import Scenario
from .scenario.scenario_file import load_scenario, scenario_from_dict
from .scenario.settings import APFSettings, ContinuousSettings, Mission, OCPSettings, TimeToGoSettings
from .scenario.hybrid_settings import HybridSettings
from .world.gridded import GridField, read_grid
from .zermelo.field import TimeToGo, time_to_go  # the function: apf_ocp.time_to_go(scenario)
from .world import vehicles, potentials, fields
from .figures import plots

# The modules users imported before the subpackages (apf_ocp.vehicles, apf_ocp.potentials,
# apf_ocp.fields, apf_ocp.plots) stay importable under their old names:
# ``from apf_ocp.vehicles import Motorboat`` still works (docs/changelog.md).
for _module in (vehicles, potentials, fields, plots):
    _sys.modules.setdefault(f"{__name__}.{_module.__name__.rsplit('.', 1)[1]}", _module)
del _module
# ``from apf_ocp.time_to_go import TimeToGo`` reads the field's module, as before; the attribute
# apf_ocp.time_to_go is the function (below); the subpackage is apf_ocp.zermelo
_sys.modules.setdefault(f"{__name__}.time_to_go", _sys.modules[f"{__name__}.zermelo.field"])

from .version import __version__  # noqa: E402
__all__ = ["solve", "METHODS", "ScenarioError", "Scenario", "Island", "APFSettings", "Mission", "OCPSettings", "ContinuousSettings", "HybridSettings", "TimeToGoSettings", "load_scenario",
           "scenario_from_dict", "compile_model", "Model", "Result", "Compute", "ParabolicStream",
           "Sandbar", "Uniform", "LinearShear", "ExpressionField", "UserField", "SumField", "Wind",
           "GridField", "read_grid", "TimeToGo", "time_to_go", "vehicles", "potentials", "fields", "plots"]
