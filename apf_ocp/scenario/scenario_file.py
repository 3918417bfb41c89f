"""Scenario files: a TOML file (or a TOML-shaped dict) in, a validated
:class:`~apf_ocp.scenario.Scenario` out.

Every problem is a :class:`~apf_ocp.errors.ScenarioError` naming the file, the
dotted key (``apf.Q``, ``obstacles[1].radius``, ``stream.sandbars[0].sigma_x``)
and what is wrong; unknown keys are rejected with a "did you mean" hint.  The
keys of each table are the fields of the dataclass it becomes, so a table is
read by checking its keys and passing it to the dataclass, which checks the
values.  The file format is documented in docs/scenarios.md.
"""
from __future__ import annotations

import copy
import dataclasses
import os
import re
from typing import Any

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from ..world import potentials as P
from ..checks import boolean, choice, matrix2, number, string, vector2
from ..errors import ScenarioError
from ..world.islands import Island
from .scenario import Scenario
from .stream_file import (PLANNER_KEYS, PROFILE_KEYS, PROFILES, SANDBAR_KEYS, STREAM_KEYS, WIND_KEYS,  # noqa: F401
                          read_current, read_planner, read_wind, start_of)
from .toml_table import Table, required, union
from .hybrid_settings import HybridSettings
from .settings import APFSettings, ContinuousSettings, Mission, OCPSettings, TimeToGoSettings, toml_keys
from ..world.vehicles import VEHICLE_TYPES, Vehicle


# ---------------------------------------------------------------- the keys of each table

#: the settings tables, each read straight into its dataclass
SECTIONS = {"apf": APFSettings, "ocp": OCPSettings, "continuous": ContinuousSettings, "hybrid": HybridSettings,
            "time_to_go": TimeToGoSettings}
#: obstacle keys that are not the potential's field name (TOML key -> field)
OBSTACLE_FIELD_NAMES = {"lambda": "lam"}
#: an ellipse obstacle's Q is the APF's ``apf.Q``, not a key of its own
OBSTACLE_FIELDS_FROM_APF = ("Q",)


def _obstacle_key(field_name: str) -> str:
    """The TOML key of an obstacle potential's field."""
    return {field: key for key, field in OBSTACLE_FIELD_NAMES.items()}.get(field_name, field_name)


def _obstacle_keys(cls) -> tuple:
    return tuple(_obstacle_key(name) for name in toml_keys(cls) if name not in OBSTACLE_FIELDS_FROM_APF)


VEHICLE_KEYS = ("type",) + union(*(toml_keys(cls) for cls in VEHICLE_TYPES.values()))
MISSION_KEYS = ("start", "goal") + toml_keys(Mission)
OBSTACLE_KEYS = ("type",) + union(*(_obstacle_keys(cls) for cls in P.REPULSIVE_TYPES.values()))
APF_KEYS = toml_keys(APFSettings)
OCP_KEYS = toml_keys(OCPSettings)
CONTINUOUS_KEYS = toml_keys(ContinuousSettings)
HYBRID_KEYS = toml_keys(HybridSettings)
ISLAND_KEYS = toml_keys(Island)
TOP_KEYS = ("name", "description", "stream", "wind", "vehicle", "mission", "obstacles", "islands", "planner") + tuple(SECTIONS)

#: keys a file must give although the Python class has a default
VEHICLE_REQUIRED = {"heading_boat": ("speed",)}


def _nonnegative(value, key):
    return number(value, key, nonnegative=True)


def _positive(value, key):
    return number(value, key, positive=True)


# Elements of [[stream.sandbars]] and [[obstacles]] are checked here, so that an
# error names the element (obstacles[1].radius); the dataclasses' own checks do
# not know the index.  A radius of 0 switches an obstacle off (the Listings).
OBSTACLE_CHECKS = {"xc": number, "yc": number, "radius": _nonnegative, "mu": _nonnegative,
                   "about_origin": boolean, "lambda": _nonnegative, "N": matrix2, "sigma": _positive,
                   "eps": _nonnegative}


# ---------------------------------------------------------------- readers


def _read_vehicle(t: Table) -> Vehicle:
    kind = choice(t.get("type", required=True), t.key("type"), tuple(VEHICLE_TYPES))
    cls = VEHICLE_TYPES[kind]
    own = toml_keys(cls)
    for k in VEHICLE_KEYS[1:]:
        if t.has(k) and k not in own:
            raise ScenarioError(f"is not a setting of a {kind}", t.key(k))
    for k in VEHICLE_REQUIRED.get(kind, ()):
        t.get(k, required=True)
    # every vehicle setting is a number; the vehicle checks its range under the same key
    return cls(**{k: number(t.get(k), t.key(k), allow_inf=True) for k in own if t.has(k)})


def _read_mission(t: Table):
    start = vector2(t.get("start", required=True), t.key("start"))
    goal = vector2(t.get("goal", required=True), t.key("goal"))
    return start, goal, Mission(**{k: v for k, v in t.data.items() if k not in ("start", "goal")})


def _read_obstacle(t: Table, apf_Q):
    """One [[obstacles]] table -> a repulsive potential, or None when switched off."""
    kind = choice(t.get("type", "ellipse"), t.key("type"), tuple(P.REPULSIVE_TYPES))
    cls = P.REPULSIVE_TYPES[kind]
    own = _obstacle_keys(cls)
    for k in OBSTACLE_KEYS[1:]:
        if t.has(k) and k not in own:
            raise ScenarioError(f"is not a setting of a {kind} obstacle", t.key(k))
    kw = {}
    for field in dataclasses.fields(cls):
        if field.name in OBSTACLE_FIELDS_FROM_APF:
            kw[field.name] = apf_Q
            continue
        key = _obstacle_key(field.name)
        if required(field) or t.has(key):
            kw[field.name] = OBSTACLE_CHECKS[key](t.get(key, required=True), t.key(key))
            if key == "radius" and kw[field.name] == 0:  # the Listings switch an obstacle off with radius 0
                return None
    return cls(**kw)


def _read_obstacles(items, apf_Q) -> tuple:
    if not isinstance(items, list):
        raise ScenarioError("expected an array of tables [[obstacles]]", "obstacles")
    obstacles = (_read_obstacle(Table(item, f"obstacles[{i}]", OBSTACLE_KEYS), apf_Q)
                 for i, item in enumerate(items))
    return tuple(o for o in obstacles if o is not None)


def _read_islands(items) -> tuple:
    """[[islands]] -> Island dataclasses; an error names the element (islands[1].radius)."""
    if not isinstance(items, list):
        raise ScenarioError("expected an array of tables [[islands]]", "islands")
    out = []
    for i, item in enumerate(items):
        t = Table(item, f"islands[{i}]", ISLAND_KEYS)
        try:
            out.append(Island(center=t.get("center", required=True), radius=t.get("radius"),
                              semi_axes=t.get("semi_axes"), angle_deg=t.get("angle_deg", 0.0)))
        except ScenarioError as err:  # the dataclass names "islands.radius": put the index in
            key = err.key.replace("islands", f"islands[{i}]", 1) if err.key else f"islands[{i}]"
            raise ScenarioError(err.problem, key) from None
    return tuple(out)


def _read_settings(top: Table, section: str):
    """A settings table, straight into its dataclass (which checks every value)."""
    cls = SECTIONS[section]
    return cls(**top.table(section, toml_keys(cls)).data)


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Build a validated :class:`Scenario` from a TOML-shaped dictionary."""
    try:
        top = Table(data, "", TOP_KEYS)
        name = string(top.get("name", os.path.splitext(os.path.basename(source))[0] or "scenario"), "name")
        if top.has("description"):
            string(top.get("description"), "description")
        base_dir = os.path.dirname(os.path.abspath(source)) if os.path.exists(source) else None
        current, width = read_current(top.table("stream", STREAM_KEYS), base_dir)
        mission_table = top.table("mission", MISSION_KEYS)
        wind = read_wind(top.table("wind", WIND_KEYS), start_of(mission_table), base_dir) if top.has("wind") else None
        planner = read_planner(top.table("planner", PLANNER_KEYS), base_dir)
        vehicle = _read_vehicle(top.table("vehicle", VEHICLE_KEYS))
        start, goal, mission = _read_mission(mission_table)
        apf = _read_settings(top, "apf")
        obstacles = _read_obstacles(top.get("obstacles", []), apf.Q)
        islands = _read_islands(top.get("islands", []))
        return Scenario(name=name, current=current, vehicle=vehicle, start=start, goal=goal, wind=wind,
                        obstacles=obstacles, islands=islands, apf=apf, mission=mission, ocp=_read_settings(top, "ocp"),
                        continuous=_read_settings(top, "continuous"), hybrid=_read_settings(top, "hybrid"),
                        width=width, planner_current=planner, time_to_go=_read_settings(top, "time_to_go"),
                        source=source)
    except ScenarioError as err:
        raise err.located(source) from None


# ---------------------------------------------------------------- files and overrides


def parse_override(text: str) -> tuple[str, Any]:
    """``"KEY=VALUE"`` -> (dotted key, value); VALUE is read as a TOML value
    (number, boolean, string, array), falling back to a bare string."""
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError(f"expected KEY=VALUE, got {text!r}", source="--set")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"bad key in {text!r}", source="--set")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _key_parts(key: str) -> list:
    """``"stream.sandbars[0].x"`` -> ["stream", "sandbars", 0, "x"]: dotted names, each
    optionally followed by list indices."""
    parts = []
    for name in key.split("."):
        m = re.fullmatch(r"([^\[\]]+)((?:\[\d+\])*)", name.strip())
        if m is None:
            raise ScenarioError(f"bad key {key!r} (expected dotted names, each optionally with [index])", key,
                                "--set")
        parts.append(m.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return parts


def apply_overrides(data: dict, overrides) -> dict:
    """Apply dotted-key overrides to a TOML-shaped dict (a copy); values are
    validated later with the rest of the scenario.  ``overrides`` is a mapping
    or a sequence of ``"KEY=VALUE"`` strings or (key, value) pairs, applied in order; a
    key may index into arrays, ``mission.start[0]`` or ``stream.sandbars[1].x``."""
    data = copy.deepcopy(data)
    items = overrides.items() if isinstance(overrides, dict) else (
        tuple(o) if isinstance(o, (tuple, list)) and len(o) == 2 else parse_override(o) for o in overrides)
    for key, value in items:
        parts = _key_parts(key)
        node = data
        for depth, part in enumerate(parts):
            where = key if depth == len(parts) - 1 else ".".join(str(p) for p in parts[:depth + 1])
            if isinstance(part, int):
                if not isinstance(node, list) or part >= len(node):
                    size = f"an array of {len(node)}" if isinstance(node, list) else "not an array"
                    raise ScenarioError(f"index {part} is out of range ({size})", key, "--set")
            elif not isinstance(node, dict):
                raise ScenarioError(f"{where} is not inside a table", key, "--set")
            if depth == len(parts) - 1:
                node[part] = copy.deepcopy(value)  # the caller's value stays the caller's
                break
            child = node[part] if isinstance(part, int) else node.get(part)
            if child is None:
                child = node[part] = {} if isinstance(parts[depth + 1], str) else None
                if child is None:
                    raise ScenarioError(f"{where} is not an array", key, "--set")
            if not isinstance(child, (dict, list)):
                raise ScenarioError(f"{where} is not a table or an array", key, "--set")
            node = child
    return data


def read_toml(path) -> dict:
    """The raw table of a scenario file, with clear errors for missing or malformed files."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError("no such file", source=path) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, not a scenario file", source=path) from None
    except PermissionError:
        raise ScenarioError("permission denied", source=path) from None
    except UnicodeDecodeError:
        raise ScenarioError("not a text (UTF-8) file", source=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"TOML syntax error: {exc}", source=path) from None


def load_scenario(path, overrides=None) -> Scenario:
    """Read and validate a scenario file; ``overrides`` are dotted ``KEY=VALUE``
    strings (a single string is one override) or a ``{key: value}`` mapping,
    checked like the file itself."""
    if isinstance(overrides, str):  # one override, not a sequence of one-character overrides
        overrides = [overrides]
    elif overrides is not None and not isinstance(overrides, (dict, list, tuple)):
        raise ScenarioError("expected a list of KEY=VALUE strings or a {key: value} dict, got "
                            f"{type(overrides).__name__}", "overrides", "<python>")
    data = read_toml(path)
    if overrides:
        try:
            data = apply_overrides(data, overrides)
        except ScenarioError as err:
            raise err.located(os.fspath(path)) from None
    return scenario_from_dict(data, source=os.fspath(path))
