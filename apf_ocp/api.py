"""``solve(scenario, method, **options) -> Result``: one entry point for every method.

Methods are plugins chosen by name; later capabilities register theirs in
``METHODS``.  The CLI's ``solve`` command is a thin layer over this function.
"""
from __future__ import annotations

import difflib
import os

from .errors import ScenarioError
from .guidance.apf import run_apf
from .guidance.continuous import run_continuous
from .guidance.hybrid import run_hybrid
from .ocp import run_ocp
from .results import Result
from .scenario import Scenario
from .scenario_file import load_scenario


#: method name -> callable(scenario, **options) -> Result
METHODS = {"apf": run_apf, "ocp": run_ocp, "continuous": run_continuous, "hybrid": run_hybrid}


def check_method(method: str) -> str:
    if not isinstance(method, str) or method not in METHODS:
        hint = difflib.get_close_matches(str(method), list(METHODS), n=1)
        extra = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise ScenarioError(f"unknown method {method!r}; available: {', '.join(METHODS)}{extra}", "--method")
    return method


def solve(scenario, method: str = "apf", overrides=None, **options) -> Result:
    """Run ``method`` on ``scenario`` (a :class:`Scenario` or a path to a TOML file,
    with optional ``overrides`` as for :func:`load_scenario`)."""
    check_method(method)
    if isinstance(scenario, (str, os.PathLike)):
        scenario = load_scenario(scenario, overrides)
    elif overrides:
        raise ScenarioError("overrides apply to scenario files; use Scenario.replace() in Python", "overrides")
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"expected a Scenario or a file path, got {type(scenario).__name__}", "scenario")
    return METHODS[method](scenario, **options)
