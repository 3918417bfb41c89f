"""A benchmark spec (``benchmarks/*.toml``): named cases, methods, variants, repeats and mode.

    name = "thesis"
    repeats = 7            # timed repeats per record (every figure a median, with min and max)
    warmups = 1            # untimed runs first (builds the seeding NLPs, fills caches)
    mode = "in_process"    # or "fresh": a new Python process per repeat, build included, imports apart
    reference = "ipopt"    # report.md's ratios are against this variant
    noise = 0.25           # --baseline: slower when a median exceeds the old one by this fraction ...
    min_change_s = 0.002   # ... and by this many seconds

    [quick]                # what --quick changes (any of repeats, warmups, cases, variants, nodes)
    repeats = 3

    [[case]]
    name = "table_3_1"
    scenario = "../problems/thesis/sailboat_table_3_1.toml"   # relative to the spec, or packaged "thesis/..."
    set = ["ocp.nodes=30"]
    methods = ["ocp"]
    variants = ["ipopt", "fatrop"]

    [variant.fatrop]
    set = ["ocp.solver=fatrop", "hybrid.solver=fatrop"]
    # also: nodes = [25, 50], horizons = [1.0, 2.0], backend = "c", codegen = true,
    #       peer = "rockit", mode = "fresh", repeats = 3, methods = ["ocp"]

Every key is checked: a bad one is a ScenarioError naming the file and key.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

from ..checks import boolean, choice, integer, number
from ..errors import ScenarioError
from ..resources import problem_path
from ..scenario.scenario_file import load_scenario, read_toml

MODES = ("in_process", "fresh")
METHODS = ("ocp", "apf", "continuous", "hybrid")
TOP_KEYS = ("name", "description", "repeats", "warmups", "mode", "reference", "noise", "min_change_s", "quick",
            "case", "variant")
CASE_KEYS = ("name", "scenario", "set", "methods", "variants")
VARIANT_KEYS = ("set", "nodes", "horizons", "backend", "codegen", "peer", "mode", "repeats", "methods",
                "description")
QUICK_KEYS = ("repeats", "warmups", "cases", "variants", "nodes")


@dataclass(frozen=True)
class Variant:
    """How a case is run: scenario overrides, a size list (``nodes`` for the OCP,
    ``horizons`` for the hybrid, each value one record), the generated C
    (``backend = "c"`` in Python, ``codegen = true`` in the pure-C harness), or a
    peer library solving the same problem (``peer``)."""
    name: str
    set: tuple = ()
    nodes: tuple = ()
    horizons: tuple = ()
    backend: str = "casadi"
    codegen: bool = False
    peer: str = ""
    mode: str = ""
    repeats: int = 0
    methods: tuple = ()
    description: str = ""

    def applies_to(self, method: str) -> bool:
        if self.methods:
            return method in self.methods
        tables = {s.split(".", 1)[0] for s in self.set}
        if self.set and tables <= set(METHODS):  # only method settings: those methods' variant
            return method in tables
        if self.peer or self.nodes:
            return method == "ocp"
        if self.horizons:
            return method == "hybrid"
        if self.backend == "c":
            return method in ("apf", "continuous", "hybrid")
        return True


@dataclass(frozen=True)
class Case:
    name: str
    scenario: str
    set: tuple = ()
    methods: tuple = ("ocp",)
    variants: tuple = ("default",)


@dataclass(frozen=True)
class BenchSpec:
    name: str
    source: str
    cases: tuple
    variants: dict
    description: str = ""
    repeats: int = 5
    warmups: int = 1
    mode: str = "in_process"
    reference: str = ""
    noise: float = 0.25
    min_change_s: float = 0.002
    quick: dict = field(default_factory=dict)

    def quick_spec(self) -> "BenchSpec":
        """The spec as ``--quick`` runs it."""
        q = self.quick
        cases = tuple(c for c in self.cases if not q.get("cases") or c.name in q["cases"])
        keep = q.get("variants")
        if keep:
            cases = tuple(dataclasses.replace(c, variants=tuple(v for v in c.variants if v in keep)) for c in cases)
        variants = {name: (dataclasses.replace(v, nodes=tuple(n for n in v.nodes if n in q["nodes"]) or v.nodes[:1])
                           if q.get("nodes") and v.nodes else v) for name, v in self.variants.items()}
        variants = {k: (dataclasses.replace(v, repeats=min(v.repeats, q.get("repeats", v.repeats))) if v.repeats
                        else v) for k, v in variants.items()}
        return dataclasses.replace(self, cases=cases, variants=variants, repeats=q.get("repeats", self.repeats),
                                   warmups=q.get("warmups", self.warmups))


def _strings(value, key, source) -> tuple:
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise ScenarioError("expected a list of strings", key, source)
    return tuple(value)


def _table(value, key, source, allowed) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError("expected a table", key, source)
    for k in value:
        if k not in allowed:
            raise ScenarioError(f"unknown key; allowed: {', '.join(allowed)}", f"{key}.{k}" if key else k, source)
    return value


def _located(fn, source):
    try:
        return fn()
    except ScenarioError as err:
        raise err.located(source) from None


def _variant(name, data, source) -> Variant:
    key = f"variant.{name}"
    d = _table(data, key, source, VARIANT_KEYS)
    kw = {"name": name}
    if "set" in d:
        kw["set"] = _strings(d["set"], f"{key}.set", source)
    for size in ("nodes", "horizons"):
        if size in d:
            values = d[size]
            if not isinstance(values, list) or not values:
                raise ScenarioError("expected a non-empty list of numbers", f"{key}.{size}", source)
            kw[size] = tuple(_located(lambda v=v: integer(v, f"{key}.{size}", lo=2, hi=5000) if size == "nodes"
                                      else number(v, f"{key}.{size}", positive=True), source) for v in values)
    if "backend" in d:
        kw["backend"] = _located(lambda: choice(d["backend"], f"{key}.backend", ("casadi", "c")), source)
    if "codegen" in d:
        kw["codegen"] = _located(lambda: boolean(d["codegen"], f"{key}.codegen"), source)
    if "peer" in d:
        from .peers import PEERS
        kw["peer"] = _located(lambda: choice(d["peer"], f"{key}.peer", tuple(PEERS)), source)
    if "mode" in d:
        kw["mode"] = _located(lambda: choice(d["mode"], f"{key}.mode", MODES), source)
    if "repeats" in d:
        kw["repeats"] = _located(lambda: integer(d["repeats"], f"{key}.repeats", lo=1, hi=1000), source)
    if "methods" in d:
        kw["methods"] = _strings(d["methods"], f"{key}.methods", source)
        for m in kw["methods"]:
            if m not in METHODS:
                raise ScenarioError(f"unknown method {m!r}; available: {', '.join(METHODS)}", f"{key}.methods", source)
    if "description" in d:
        kw["description"] = str(d["description"])
    return Variant(**kw)


def resolve_scenario(path: str, spec_dir: Path, key: str, source: str) -> str:
    """A case's scenario file: relative to the spec's folder, else a packaged problem."""
    candidate = (spec_dir / path).resolve()
    if candidate.is_file():
        return str(candidate)
    try:
        packaged = problem_path(path)
        if os.path.isfile(packaged):
            return str(packaged)
    except (ScenarioError, OSError, ValueError):
        pass
    raise ScenarioError(f"no scenario file {path!r} (relative to {spec_dir}, or packaged as problems/{path})",
                        key, source)


def load_spec(path) -> BenchSpec:
    """Read and check a spec file (see the module docstring)."""
    path = Path(path)
    source = str(path)
    data = read_toml(path)
    _table(data, "", source, TOP_KEYS)
    variants = {"default": Variant("default")}
    raw_variants = data.get("variant", {})
    _table(raw_variants, "variant", source, tuple(raw_variants) if isinstance(raw_variants, dict) else ())
    for name, v in raw_variants.items():
        variants[name] = _variant(name, v, source)
    cases = data.get("case")
    if not isinstance(cases, list) or not cases:
        raise ScenarioError("a spec needs at least one [[case]]", "case", source)
    out_cases, names = [], set()
    for i, c in enumerate(cases):
        key = f"case[{i}]"
        _table(c, key, source, CASE_KEYS)
        if "name" not in c or not isinstance(c["name"], str) or not c["name"]:
            raise ScenarioError("every case needs a name (a string)", f"{key}.name", source)
        if c["name"] in names:
            raise ScenarioError(f"case {c['name']!r} is named twice", f"{key}.name", source)
        names.add(c["name"])
        if "scenario" not in c or not isinstance(c["scenario"], str):
            raise ScenarioError("every case needs a scenario file", f"{key}.scenario", source)
        methods = _strings(c.get("methods", ["ocp"]), f"{key}.methods", source)
        for m in methods:
            if m not in METHODS:
                raise ScenarioError(f"unknown method {m!r}; available: {', '.join(METHODS)}", f"{key}.methods", source)
        vnames = _strings(c.get("variants", ["default"]), f"{key}.variants", source)
        for v in vnames:
            if v not in variants:
                raise ScenarioError(f"unknown variant {v!r}; defined: {', '.join(variants)}", f"{key}.variants",
                                    source)
        out_cases.append(Case(c["name"], resolve_scenario(c["scenario"], path.parent, f"{key}.scenario", source),
                              _strings(c.get("set", []), f"{key}.set", source), methods, vnames))
    kw = {}
    for k, check in (("repeats", lambda v, k: integer(v, k, lo=1, hi=1000)),
                     ("warmups", lambda v, k: integer(v, k, lo=0, hi=100)),
                     ("mode", lambda v, k: choice(v, k, MODES)),
                     ("noise", lambda v, k: number(v, k, nonnegative=True, hi=100.0)),
                     ("min_change_s", lambda v, k: number(v, k, nonnegative=True))):
        if k in data:
            kw[k] = _located(lambda: check(data[k], k), source)
    reference = data.get("reference", "")
    if reference and reference not in variants:
        raise ScenarioError(f"unknown variant {reference!r}; defined: {', '.join(variants)}", "reference", source)
    quick = _table(data.get("quick", {}), "quick", source, QUICK_KEYS)
    if "repeats" in quick:
        _located(lambda: integer(quick["repeats"], "quick.repeats", lo=1, hi=1000), source)
    if "warmups" in quick:
        _located(lambda: integer(quick["warmups"], "quick.warmups", lo=0, hi=100), source)
    if "nodes" in quick:
        if not isinstance(quick["nodes"], list) or not quick["nodes"]:
            raise ScenarioError("expected a non-empty list of numbers", "quick.nodes", source)
        for v in quick["nodes"]:
            _located(lambda v=v: integer(v, "quick.nodes", lo=2, hi=5000), source)
    for k, known in (("cases", names), ("variants", set(variants))):
        if k in quick:
            for name in _strings(quick[k], f"quick.{k}", source):
                if name not in known:
                    raise ScenarioError(f"unknown {k[:-1]} {name!r}; defined: {', '.join(sorted(known))}",
                                        f"quick.{k}", source)
    for i, case in enumerate(out_cases):  # every override is checked now, not when its record runs
        for vname in case.variants:
            v = variants[vname]
            try:
                load_scenario(case.scenario, list(case.set) + list(v.set))
            except ScenarioError as err:
                raise ScenarioError(f"{err} (case {case.name!r} with variant {vname!r})",
                                    f"variant.{vname}.set" if v.set else f"case[{i}].set", source) from None
    return BenchSpec(name=str(data.get("name", path.stem)), source=source, cases=tuple(out_cases),
                     variants=variants, description=str(data.get("description", "")), reference=reference,
                     quick=dict(quick), **kw)
