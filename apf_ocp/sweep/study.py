"""A study file: a base scenario, method variants, a grid and seeded random draws,
expanded into cases (docs/sweeps.md).

    name = "robustness"
    scenario = "../thesis/motorboat.toml"     # relative to the study file
    set = ["mission.t_max=300"]               # overrides of the base, like --set
    methods = ["apf", "hybrid", {label = "optimum", method = "ocp", oracle = true}]
    repeats = 1
    time_limit_s = 120
    reference = "optimum"                     # whose t_f the report divides by

    [grid]                                    # the cartesian product of these lists
    "stream.u_max" = [0, 2, 5, 10]

    [random]                                  # draws x (one value per key per draw)
    draws = 100
    seed = 2014
    keys."stream.u_max" = {dist = "uniform", low = 3, high = 7}

    [quick]                                   # the --quick variant: fewer draws, methods, grid
    draws = 4

A case is (grid point, draw, repeat, method variant); its ``case_id`` is a digest of the
resolved scenario (the Scenario dataclasses after every override), the variant and the
package version, so a changed scenario file or a new release gives new cases.  Draw k's
values come from its own generator, seeded (seed, k): they do not depend on ``draws``.
"""
from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..api import check_method
from ..errors import ScenarioError
from ..fingerprint import digest, tree
from ..scenario.scenario_file import apply_overrides, parse_override, read_toml, scenario_from_dict
from ..scenario.toml_table import Table
from ..version import __version__

STUDY_KEYS = ("name", "description", "scenario", "set", "methods", "repeats", "time_limit_s", "reference", "grid",
              "random", "quick")
METHOD_KEYS = ("label", "method", "set", "oracle")
RANDOM_KEYS = ("draws", "seed", "keys")
QUICK_KEYS = ("draws", "methods", "grid", "repeats")
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "choice": ("values",),
                 "integers": ("low", "high")}
MAX_CASES = 1_000_000


@dataclass(frozen=True)
class Variant:
    """A method as the study runs it: ``label`` names it in the results; ``set`` adds
    overrides; ``oracle`` plans on the true current (drops the scenario's forecast)."""
    label: str
    method: str
    set: tuple = ()
    oracle: bool = False


@dataclass(frozen=True)
class Case:
    case_id: str
    group: int
    variant: Variant
    params: dict
    repeat: int
    overrides: tuple  # "KEY=VALUE"-free: (key, value) pairs, base first, then grid, draw, variant


@dataclass
class Study:
    name: str
    path: str
    scenario_path: str
    base_set: tuple
    variants: tuple
    repeats: int
    time_limit_s: float
    reference: str | None
    grid: dict
    random: dict = field(default_factory=dict)
    description: str = ""

    def case_list(self) -> list[Case]:
        """Every case, in a stable order (grid point, draw, repeat, variant), each with
        its case_id.  Loads and validates every resolved scenario: a bad value in a
        grid or a draw is bad input here, before any work."""
        base = read_toml(self.scenario_path)
        keys = sorted(self.grid)
        points = list(itertools.product(*(self.grid[k] for k in keys))) or [()]
        draws = self.random.get("draws", 0)
        total = len(points) * max(draws, 1) * self.repeats * len(self.variants)
        if total > MAX_CASES:
            raise ScenarioError(f"{total} cases, more than the {MAX_CASES} a study may have",
                                "random.draws" if draws else "grid", self.path)
        cases, group = [], 0
        for point in points:
            for draw in (range(draws) if draws else [None]):
                params = dict(zip(keys, point))
                if draw is not None:
                    params.update(self.draw(draw))
                for repeat in range(self.repeats):
                    shared = list(self.base_set) + list(params.items())
                    for v in self.variants:
                        pairs = tuple(shared + [parse_override(o) for o in v.set])
                        sc = self._scenario(base, pairs, v, params)
                        # a draw is its own sample even when its values repeat another's; a label, its own method
                        cid = digest({"scenario": tree(sc), "method": v.method, "label": v.label, "oracle": v.oracle,
                                      "repeat": repeat, "draw": draw, "version": __version__})
                        case_params = {k: json_safe(x) for k, x in params.items()}
                        if draw is not None:
                            case_params["draw"] = draw
                        cases.append(Case(cid, group, v, case_params, repeat, pairs))
                    group += 1
        seen = {}
        for c in cases:
            if c.case_id in seen:
                raise ScenarioError(f"two cases resolve to the same scenario and method ({seen[c.case_id]} and "
                                    f"{c.params}, {c.variant.label}): a grid lists a value twice", "grid", self.path)
            seen[c.case_id] = (c.params, c.variant.label)
        return cases

    def draw(self, k: int) -> dict:
        """Draw k's value of every random key (its own generator, seeded (seed, k))."""
        rng = np.random.default_rng([int(self.random.get("seed", 0)), int(k)])
        out = {}
        for key in sorted(self.random.get("keys", {})):
            spec = self.random["keys"][key]
            dist = spec["dist"]
            if dist == "uniform":
                out[key] = float(rng.uniform(spec["low"], spec["high"]))
            elif dist == "normal":
                out[key] = float(rng.normal(spec["mean"], spec["std"]))
            elif dist == "integers":
                out[key] = int(rng.integers(spec["low"], spec["high"], endpoint=True))
            else:
                out[key] = spec["values"][int(rng.integers(len(spec["values"])))]
        return out

    def _scenario(self, base, pairs, variant, params):
        where = f"{self.path} (case {', '.join(f'{k}={v!r}' for k, v in params.items()) or 'base'})"
        try:
            sc = scenario_from_dict(apply_overrides(base, list(pairs)), source=self.scenario_path)
        except ScenarioError as err:
            raise ScenarioError(f"{err.problem} in {where}", err.key, self.scenario_path) from None
        return resolved(sc, variant.oracle)


def json_safe(value):
    """A parameter value as JSON can hold it: inf and nan as the strings TOML writes them."""
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, list):
        return [json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    return value


def resolved(scenario, oracle: bool):
    """The scenario a variant runs: with ``oracle``, its forecast dropped."""
    return scenario.replace(planner_current=None) if oracle else scenario


class _Typed:
    """A study table: :class:`~apf_ocp.scenario.toml_table.Table` plus typed getters."""

    def __init__(self, data, prefix, source, allowed):
        try:
            self.t = Table(data, prefix, allowed)
        except ScenarioError as err:
            raise err.located(source) from None
        self.source = source

    def get(self, name, types, default=None):
        value = self.t.get(name, default)
        if value is not default and (isinstance(value, bool) and bool not in _tuple(types)
                                     or not isinstance(value, types)):
            want = " or ".join(t.__name__ for t in _tuple(types))
            raise ScenarioError(f"expected {want}, got {type(value).__name__} {value!r}", self.t.key(name),
                                self.source)
        return value

    def required(self, name, types):
        if not self.t.has(name):
            raise ScenarioError("is required", self.t.key(name), self.source)
        return self.get(name, types)


def _tuple(types):
    return types if isinstance(types, tuple) else (types,)


def _variant(item, key: str, source: str) -> Variant:
    if isinstance(item, str):
        return Variant(label=item, method=check_method(item, key, source))
    if not isinstance(item, dict):
        raise ScenarioError(f"expected a method name or a table {{label, method, set, oracle}}, got "
                            f"{type(item).__name__}", key, source)
    t = _Typed(item, key, source, METHOD_KEYS)
    method = check_method(t.required("method", str), f"{key}.method", source)
    sets = t.get("set", list, [])
    for o in sets:
        if not isinstance(o, str):
            raise ScenarioError(f"expected KEY=VALUE strings, got {o!r}", f"{key}.set", source)
        try:
            parse_override(o)
        except ScenarioError as err:
            raise ScenarioError(err.problem, f"{key}.set", source) from None
    oracle = t.get("oracle", bool, False)
    return Variant(label=t.get("label", str, method), method=method, set=tuple(sets), oracle=oracle)


def _grid(value, key: str, source: str) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError(f"expected a table of KEY = [values], got {type(value).__name__}", key, source)
    out = {}
    for k, values in value.items():
        if not isinstance(values, list) or not values:
            raise ScenarioError("expected a non-empty list of values", f"{key}.{k}", source)
        out[k] = list(values)
    return out


def _random(value, key: str, source: str) -> dict:
    t = _Typed(value, key, source, RANDOM_KEYS)
    draws = t.required("draws", int)
    if draws < 1:
        raise ScenarioError(f"expected a whole number >= 1, got {draws!r}", f"{key}.draws", source)
    seed = t.get("seed", int, 0)
    if seed < 0:
        raise ScenarioError(f"expected a whole number >= 0, got {seed}", f"{key}.seed", source)
    keys = t.get("keys", dict, {})
    if not keys:
        raise ScenarioError("expected at least one key to draw", f"{key}.keys", source)
    for k, spec in keys.items():
        where = f"{key}.keys.{k}"
        if not isinstance(spec, dict) or spec.get("dist") not in DISTRIBUTIONS:
            raise ScenarioError(f"expected {{dist = one of {', '.join(DISTRIBUTIONS)}, ...}}", where, source)
        need = DISTRIBUTIONS[spec["dist"]]
        extra = set(spec) - set(need) - {"dist"}
        if extra:
            raise ScenarioError(f"unknown key(s) {', '.join(sorted(extra))} for dist {spec['dist']!r} (it takes "
                                f"{', '.join(need)})", where, source)
        for p in need:
            if p not in spec:
                raise ScenarioError(f"missing {p!r} for dist {spec['dist']!r}", where, source)
        if spec["dist"] == "choice":
            if not isinstance(spec["values"], list) or not spec["values"]:
                raise ScenarioError("values: expected a non-empty list", where, source)
            continue
        nums = [spec[p] for p in need]
        if any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in nums):
            raise ScenarioError(f"{', '.join(need)}: expected finite numbers, got {nums}", where, source)
        if spec["dist"] == "integers" and not all(isinstance(x, int) for x in nums):
            raise ScenarioError(f"low, high: expected whole numbers, got {nums}", where, source)
        if spec["dist"] in ("uniform", "integers") and nums[0] > nums[1]:
            raise ScenarioError(f"low ({nums[0]}) is above high ({nums[1]})", where, source)
        if spec["dist"] == "normal" and nums[1] < 0:
            raise ScenarioError(f"std must be >= 0, got {nums[1]}", where, source)
    return {"draws": draws, "seed": seed, "keys": keys}


def load_study(path, quick: bool = False) -> Study:
    """Read and check a study file (bad input is a ScenarioError naming the key)."""
    path = os.fspath(path)
    t = _Typed(read_toml(path), "", path, STUDY_KEYS)
    folder = os.path.dirname(os.path.abspath(path))
    scenario = t.required("scenario", str)
    scenario_path = scenario if os.path.isabs(scenario) else os.path.join(folder, scenario)
    if not os.path.isfile(scenario_path):
        raise ScenarioError(f"no such scenario file: {scenario_path}", "scenario", path)
    base_set = []
    for o in t.get("set", list, []):
        if not isinstance(o, str):
            raise ScenarioError(f"expected KEY=VALUE strings, got {o!r}", "set", path)
        try:
            base_set.append(parse_override(o))
        except ScenarioError as err:
            raise ScenarioError(err.problem, "set", path) from None
    quick_t = _Typed(t.get("quick", dict, {}), "quick", path, QUICK_KEYS)
    methods = quick_t.get("methods", list, None) if quick else None
    methods = methods if methods is not None else t.required("methods", list)
    if not methods:
        raise ScenarioError("expected at least one method", "methods", path)
    variants = tuple(_variant(m, f"methods[{i}]", path) for i, m in enumerate(methods))
    labels = [v.label for v in variants]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"labels must differ, got {labels}", "methods", path)
    repeats = t.get("repeats", int, 1)
    for key, value in (("repeats", repeats), ("quick.repeats", quick_t.get("repeats", int, None)),
                       ("quick.draws", quick_t.get("draws", int, None))):
        if value is not None and value < 1:
            raise ScenarioError(f"expected a whole number >= 1, got {value!r}", key, path)
    if quick and quick_t.get("repeats", int, None) is not None:
        repeats = quick_t.get("repeats", int, None)
    limit = t.get("time_limit_s", (int, float), 600.0)
    if isinstance(limit, bool) or not (limit > 0 and math.isfinite(limit)):
        raise ScenarioError(f"expected a number of seconds > 0, got {limit!r}", "time_limit_s", path)
    reference = t.get("reference", str, None)
    if reference is not None and reference not in labels:
        raise ScenarioError(f"{reference!r} is not one of the methods' labels {labels}", "reference", path)
    grid = _grid(t.get("grid", dict, {}), "grid", path)
    if quick and quick_t.get("grid", dict, None) is not None:
        grid = _grid(quick_t.get("grid", dict, None), "quick.grid", path)
    random = _random(t.get("random", dict, None), "random", path) if t.get("random", dict, None) is not None else {}
    if quick and random and quick_t.get("draws", int, None) is not None:
        random = dict(random, draws=quick_t.get("draws", int, None))
    return Study(name=t.get("name", str, os.path.splitext(os.path.basename(path))[0]), path=path,
                 scenario_path=scenario_path, base_set=tuple(base_set), variants=variants, repeats=repeats,
                 time_limit_s=float(limit), reference=reference, grid=grid, random=random,
                 description=t.get("description", str, ""))
