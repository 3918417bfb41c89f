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
import difflib
import os
from typing import Any

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

import casadi as ca

from . import fields as F
from . import potentials as P
from .checks import boolean, choice, matrix2, number, string, vector2
from .errors import ScenarioError
from .islands import Island
from .scenario import Scenario
from .settings import APFSettings, ContinuousSettings, HybridSettings, Mission, OCPSettings, toml_keys
from .vehicles import VEHICLE_TYPES, Vehicle


class _Table:
    """One TOML table with its dotted location; keys not in ``allowed`` are
    reported as unknown with a "did you mean" hint."""

    def __init__(self, data, prefix: str, allowed: tuple):
        if not isinstance(data, dict):
            raise ScenarioError(f"expected a table, got {type(data).__name__}", prefix or None)
        self.data, self.prefix, self.allowed = data, prefix, allowed
        unknown = [k for k in data if k not in allowed]
        if unknown:
            key = unknown[0]
            hint = difflib.get_close_matches(key, allowed, n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else f"; known keys: {', '.join(allowed)}"
            if not key.isprintable() or not key.strip() or key != key.strip():  # a key with newlines or escapes:
                raise ScenarioError(f"unknown key {key!r}{extra}", self.prefix or None)  # quoted, not printed raw
            raise ScenarioError(f"unknown key{extra}", self.key(key))

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def has(self, name: str) -> bool:
        return name in self.data

    def get(self, name, default=None, required=False):
        if name not in self.data:
            if required:
                raise ScenarioError("is required", self.key(name))
            return default
        return self.data[name]

    def table(self, name, allowed):
        return _Table(self.data.get(name, {}), self.key(name), allowed)


def _union(*key_lists) -> tuple:
    """The keys of several tuples, each once, in order of first appearance."""
    return tuple(dict.fromkeys(k for keys in key_lists for k in keys))


def _required(field: dataclasses.Field) -> bool:
    return field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING


# ---------------------------------------------------------------- the keys of each table

#: the settings tables, each read straight into its dataclass
SECTIONS = {"apf": APFSettings, "ocp": OCPSettings, "continuous": ContinuousSettings, "hybrid": HybridSettings}
#: stream profile -> its field (``width`` is read for every profile: it places the banks)
PROFILE_FIELDS = {"parabolic": F.ParabolicStream, "uniform": F.Uniform, "shear": F.LinearShear,
                  "expression": F.ExpressionField, "none": None}
PROFILES = tuple(PROFILE_FIELDS)
#: obstacle keys that are not the potential's field name (TOML key -> field)
OBSTACLE_FIELD_NAMES = {"lambda": "lam"}
#: an ellipse obstacle's Q is the APF's ``apf.Q``, not a key of its own
OBSTACLE_FIELDS_FROM_APF = ("Q",)


def _profile_keys(cls) -> tuple:
    return tuple(k for k in toml_keys(cls) if k != "width") if cls is not None else ()


def _obstacle_key(field_name: str) -> str:
    """The TOML key of an obstacle potential's field."""
    return {field: key for key, field in OBSTACLE_FIELD_NAMES.items()}.get(field_name, field_name)


def _obstacle_keys(cls) -> tuple:
    return tuple(_obstacle_key(name) for name in toml_keys(cls) if name not in OBSTACLE_FIELDS_FROM_APF)


PROFILE_KEYS = _union(*(_profile_keys(cls) for cls in PROFILE_FIELDS.values()))
STREAM_KEYS = ("profile", "width") + PROFILE_KEYS + ("sandbars",)
SANDBAR_KEYS = toml_keys(F.Sandbar)
WIND_KEYS = toml_keys(F.Wind)
VEHICLE_KEYS = ("type",) + _union(*(toml_keys(cls) for cls in VEHICLE_TYPES.values()))
MISSION_KEYS = ("start", "goal") + toml_keys(Mission)
OBSTACLE_KEYS = ("type",) + _union(*(_obstacle_keys(cls) for cls in P.REPULSIVE_TYPES.values()))
APF_KEYS = toml_keys(APFSettings)
OCP_KEYS = toml_keys(OCPSettings)
CONTINUOUS_KEYS = toml_keys(ContinuousSettings)
HYBRID_KEYS = toml_keys(HybridSettings)
ISLAND_KEYS = toml_keys(Island)
TOP_KEYS = ("name", "description", "stream", "wind", "vehicle", "mission", "obstacles", "islands") + tuple(SECTIONS)

#: keys a file must give although the Python class has a default
VEHICLE_REQUIRED = {"heading_boat": ("speed",)}


def _nonnegative(value, key):
    return number(value, key, nonnegative=True)


def _positive(value, key):
    return number(value, key, positive=True)


# Elements of [[stream.sandbars]] and [[obstacles]] are checked here, so that an
# error names the element (obstacles[1].radius); the dataclasses' own checks do
# not know the index.  A radius of 0 switches an obstacle off (the Listings).
SANDBAR_CHECKS = {"xc": number, "yc": number, "sigma_x": _positive, "sigma_y": _positive, "u_max": number}
OBSTACLE_CHECKS = {"xc": number, "yc": number, "radius": _nonnegative, "mu": _nonnegative,
                   "about_origin": boolean, "lambda": _nonnegative, "N": matrix2, "sigma": _positive,
                   "eps": _nonnegative}


# ---------------------------------------------------------------- readers


def _read_current(t: _Table):
    width = t.get("width")
    if width is not None:
        width = number(width, t.key("width"), positive=True)
    profile = choice(t.get("profile", "parabolic" if width is not None else "none"), t.key("profile"), PROFILES)
    cls = PROFILE_FIELDS[profile]
    if cls is None:
        base = F.Uniform(0.0, 0.0)
    else:
        clean = string if cls is F.ExpressionField else number  # the field checks the range itself
        kw = {}
        if not t.has("profile"):  # keys of another profile with the default one: say which to choose
            for k in PROFILE_KEYS:
                if t.has(k) and k not in _profile_keys(cls):
                    owners = [name for name, c in PROFILE_FIELDS.items() if c is not None and k in _profile_keys(c)]
                    raise ScenarioError(f"belongs to profile {' or '.join(map(repr, owners))}, but the profile is "
                                        f"{profile!r} (the default{' with a width' if width is not None else ''}): "
                                        f"set {t.key('profile')}", t.key(k))
        for field in dataclasses.fields(cls):
            if field.name == "width":
                if width is None:
                    raise ScenarioError(f"is required for the {profile} profile", t.key("width"))
                kw["width"] = width
            elif _required(field) or t.has(field.name):
                kw[field.name] = clean(t.get(field.name, required=True), t.key(field.name))
        base = cls(**kw)
        if cls is F.ExpressionField:  # parse now, so a bad expression is reported while reading the file
            base.velocity(ca.SX.sym("x"), ca.SX.sym("y"))
    # keys that only belong to other profiles are mistakes, not silently ignored
    for k in PROFILE_KEYS:
        if t.has(k) and k not in _profile_keys(cls):
            raise ScenarioError(f"is not used by the {profile!r} profile", t.key(k))
    parts = [base]
    bars = t.get("sandbars", [])
    if not isinstance(bars, list):
        raise ScenarioError("expected an array of tables [[stream.sandbars]]", t.key("sandbars"))
    for i, bar in enumerate(bars):
        b = _Table(bar, f"{t.key('sandbars')}[{i}]", SANDBAR_KEYS)
        parts.append(F.Sandbar(**{k: SANDBAR_CHECKS[k](b.get(k, required=True), b.key(k)) for k in SANDBAR_KEYS}))
    current = parts[0] if len(parts) == 1 else F.SumField(tuple(parts))
    return current, width


def _read_wind(t: _Table) -> F.Wind:
    # both keys are required in a file; the Wind checks the range under the same keys
    return F.Wind(**{k: number(t.get(k, required=True), t.key(k)) for k in WIND_KEYS})


def _read_vehicle(t: _Table) -> Vehicle:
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


def _read_mission(t: _Table):
    start = vector2(t.get("start", required=True), t.key("start"))
    goal = vector2(t.get("goal", required=True), t.key("goal"))
    return start, goal, Mission(**{k: v for k, v in t.data.items() if k not in ("start", "goal")})


def _read_obstacle(t: _Table, apf_Q):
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
        if _required(field) or t.has(key):
            kw[field.name] = OBSTACLE_CHECKS[key](t.get(key, required=True), t.key(key))
            if key == "radius" and kw[field.name] == 0:  # the Listings switch an obstacle off with radius 0
                return None
    return cls(**kw)


def _read_obstacles(items, apf_Q) -> tuple:
    if not isinstance(items, list):
        raise ScenarioError("expected an array of tables [[obstacles]]", "obstacles")
    obstacles = (_read_obstacle(_Table(item, f"obstacles[{i}]", OBSTACLE_KEYS), apf_Q)
                 for i, item in enumerate(items))
    return tuple(o for o in obstacles if o is not None)


def _read_islands(items) -> tuple:
    """[[islands]] -> Island dataclasses; an error names the element (islands[1].radius)."""
    if not isinstance(items, list):
        raise ScenarioError("expected an array of tables [[islands]]", "islands")
    out = []
    for i, item in enumerate(items):
        t = _Table(item, f"islands[{i}]", ISLAND_KEYS)
        try:
            out.append(Island(center=t.get("center", required=True), radius=t.get("radius"),
                              semi_axes=t.get("semi_axes"), angle_deg=t.get("angle_deg", 0.0)))
        except ScenarioError as err:  # the dataclass names "islands.radius": put the index in
            key = err.key.replace("islands", f"islands[{i}]", 1) if err.key else f"islands[{i}]"
            raise ScenarioError(err.problem, key) from None
    return tuple(out)


def _read_settings(top: _Table, section: str):
    """A settings table, straight into its dataclass (which checks every value)."""
    cls = SECTIONS[section]
    return cls(**top.table(section, toml_keys(cls)).data)


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Build a validated :class:`Scenario` from a TOML-shaped dictionary."""
    try:
        top = _Table(data, "", TOP_KEYS)
        name = string(top.get("name", os.path.splitext(os.path.basename(source))[0] or "scenario"), "name")
        if top.has("description"):
            string(top.get("description"), "description")
        current, width = _read_current(top.table("stream", STREAM_KEYS))
        wind = _read_wind(top.table("wind", WIND_KEYS)) if top.has("wind") else None
        vehicle = _read_vehicle(top.table("vehicle", VEHICLE_KEYS))
        start, goal, mission = _read_mission(top.table("mission", MISSION_KEYS))
        apf = _read_settings(top, "apf")
        obstacles = _read_obstacles(top.get("obstacles", []), apf.Q)
        islands = _read_islands(top.get("islands", []))
        return Scenario(name=name, current=current, vehicle=vehicle, start=start, goal=goal, wind=wind,
                        obstacles=obstacles, islands=islands, apf=apf, mission=mission, ocp=_read_settings(top, "ocp"),
                        continuous=_read_settings(top, "continuous"), hybrid=_read_settings(top, "hybrid"),
                        width=width, source=source)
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


def apply_overrides(data: dict, overrides) -> dict:
    """Apply dotted-key overrides to a TOML-shaped dict (a copy); values are
    validated later with the rest of the scenario.  ``overrides`` is a mapping
    or a list of ``"KEY=VALUE"`` strings."""
    data = copy.deepcopy(data)
    items = overrides.items() if isinstance(overrides, dict) else (parse_override(o) for o in overrides)
    for key, value in items:
        parts = key.split(".")
        node = data
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ScenarioError(f"{'.'.join(parts[:depth + 1])} is not a table", key, "--set")
            node = child
        node[parts[-1]] = value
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
