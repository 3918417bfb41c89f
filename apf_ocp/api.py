"""``solve(scenario, method, **options) -> Result``: one entry point for every method.

Methods are plugins chosen by name; later capabilities register theirs in
``METHODS`` (and, when they have a settings table, in ``SETTINGS``).  The CLI's
``solve`` command is a thin layer over this function.
"""
from __future__ import annotations

import dataclasses
import difflib
import inspect
import os

from .errors import ScenarioError
from .guidance.apf import run_apf
from .guidance.continuous import run_continuous
from .guidance.hybrid import run_hybrid
from .ocp import run_ocp
from .sim.results import Result
from .scenario.scenario import Scenario
from .scenario.scenario_file import load_scenario
from .scenario.settings import toml_keys


#: method name -> callable(scenario, **options) -> Result
METHODS = {"apf": run_apf, "ocp": run_ocp, "continuous": run_continuous, "hybrid": run_hybrid}

#: method name -> the Scenario field that holds its settings; solve()'s keywords
#: may be any field of that dataclass (ocp -> OCPSettings, ...)
SETTINGS = {"apf": "apf", "ocp": "ocp", "continuous": "continuous", "hybrid": "hybrid"}


def check_method(method, key: str = "method", source: str | None = "<python>") -> str:
    """``method`` if it names a method of ``METHODS``; else a ScenarioError naming
    ``key`` (``"method"`` from Python, ``"--method"`` from the CLI), with a hint."""
    if isinstance(method, str) and method in METHODS:
        return method
    names = list(METHODS)
    if not isinstance(method, str):
        raise ScenarioError(f"expected a method name, one of {', '.join(names)}; got {type(method).__name__}",
                            key, source)
    hint = {m.lower(): m for m in names}.get(method.strip().lower())
    if hint is None:
        close = difflib.get_close_matches(method.strip().lower(), names, n=1)
        hint = close[0] if close else None
    extra = f" (did you mean {hint!r}?)" if hint else ""
    raise ScenarioError(f"unknown method {method!r}; available: {', '.join(names)}{extra}", key, source)


def method_options(method: str) -> tuple:
    """The keywords the method's run function takes itself (``progress``, the
    ocp's ``starts``); solve() passes these through unchanged."""
    try:
        params = list(inspect.signature(METHODS[method]).parameters.values())[1:]
    except (TypeError, ValueError):  # a plugin without an inspectable signature
        return ()
    return tuple(p.name for p in params
                 if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY))


def with_settings(scenario: Scenario, method: str, **changes) -> Scenario:
    """``scenario`` with fields of ``method``'s settings dataclass replaced:
    ``with_settings(sc, "ocp", nodes=60)`` is
    ``sc.replace(ocp=dataclasses.replace(sc.ocp, nodes=60))``.  A name that is
    not a field is a ScenarioError naming it, with a did-you-mean."""
    if not changes:
        return scenario
    attr = SETTINGS.get(method)
    if attr is None:
        raise ScenarioError(f"method {method!r} has no settings table; unknown option(s) "
                            f"{', '.join(sorted(changes))}", next(iter(changes)), "<python>")
    current = getattr(scenario, attr)
    fields = list(toml_keys(type(current)))
    own = list(method_options(method))
    for name in changes:
        if name not in fields:
            close = difflib.get_close_matches(name, fields + own, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            others = [m for m, a in SETTINGS.items() if m != method and name in toml_keys(type(getattr(scenario, a)))]
            if others and not close:
                hint = (f"; {name!r} is a setting of method{'s' if len(others) > 1 else ''} "
                        f"{', '.join(map(repr, others))}")
            raise ScenarioError(f"not a keyword of solve(..., {method!r}): neither a field of "
                                f"{type(current).__name__} ({', '.join(fields)}) nor an option "
                                f"({', '.join(own)}){hint}", name, "<python>")
    try:
        return scenario.replace(**{attr: dataclasses.replace(current, **changes)})
    except ScenarioError as err:
        raise err.located("<python>") from None


def solve(scenario, method: str = "apf", overrides=None, **options) -> Result:
    """Run ``method`` on ``scenario`` (a :class:`Scenario` or a path to a TOML file,
    with optional ``overrides`` as for :func:`load_scenario`).

    ``options`` are the run function's own keywords (``progress``; for ocp also
    ``starts``) and any field of the method's settings dataclass, e.g.
    ``solve(sc, "ocp", nodes=60)`` or ``solve(sc, "apf", dt=0.05)``.
    """
    check_method(method)
    if isinstance(scenario, (str, os.PathLike)):
        scenario = load_scenario(scenario, overrides)
    elif overrides:
        raise ScenarioError("overrides apply to scenario files; use Scenario.replace() or solve()'s "
                            "keywords in Python", "overrides", "<python>")
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"expected a Scenario or a file path, got {type(scenario).__name__}", "scenario",
                            "<python>")
    if method not in SETTINGS:  # a plugin without a settings table checks its own options
        return METHODS[method](scenario, **options)
    own = method_options(method)
    passed = {k: v for k, v in options.items() if k in own}
    scenario = with_settings(scenario, method, **{k: v for k, v in options.items() if k not in own})
    if getattr(getattr(scenario, SETTINGS[method]), "backend", "casadi") == "c" and "functions" in own:
        from .codegen.backend import c_functions  # generated C, loaded back (built on first use)
        passed.setdefault("functions", c_functions(scenario, method))
    return METHODS[method](scenario, **passed)
