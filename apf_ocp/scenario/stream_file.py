"""The flow tables of a scenario file: ``[stream]`` (a profile, an expression or
gridded data, plus sandbars), ``[wind]`` and ``[planner]`` (the planner's own
model of the current: a forecast).  Every error names the key; docs/scenarios.md
and docs/flows.md document the keys.
"""
from __future__ import annotations

import dataclasses

import casadi as ca

from ..world import fields as F
from ..checks import choice, number, string, vector2
from ..errors import ScenarioError
from ..world.gridded import METHODS, OUTSIDE, read_grid
from .settings import toml_keys
from .toml_table import Table, required, union

#: stream profile -> its field (``width`` is read for every profile: it places the banks);
#: "data" is gridded data from the file named by ``data``
PROFILE_FIELDS = {"parabolic": F.ParabolicStream, "uniform": F.Uniform, "shear": F.LinearShear,
                  "expression": F.ExpressionField, "none": None, "data": None}
PROFILES = tuple(PROFILE_FIELDS)
#: the keys of gridded data, in [stream], [wind] and [planner.stream]
DATA_KEYS = ("data", "variables", "dims", "interpolation", "outside", "time_offset")


def _profile_keys(cls) -> tuple:
    return tuple(k for k in toml_keys(cls) if k != "width") if cls is not None else ()


PROFILE_KEYS = union(*(_profile_keys(cls) for cls in PROFILE_FIELDS.values()))
STREAM_KEYS = ("profile", "width") + PROFILE_KEYS + ("sandbars",) + DATA_KEYS
SANDBAR_KEYS = toml_keys(F.Sandbar)
WIND_KEYS = ("speed", "direction_deg", "speed_expr", "direction_expr") + DATA_KEYS
PLANNER_KEYS = ("stream",)


def _positive(value, key):
    return number(value, key, positive=True)


SANDBAR_CHECKS = {"xc": number, "yc": number, "sigma_x": _positive, "sigma_y": _positive, "u_max": number}


def read_data(t: Table, base_dir):
    """The gridded field named by ``t``'s ``data`` key (a path, relative to the scenario file)."""
    path = string(t.get("data"), t.key("data"))
    names = {}
    for k in ("variables", "dims"):
        if t.has(k):
            value = t.get(k)
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise ScenarioError("expected a list of names", t.key(k))
            names[k] = value
    interpolation = choice(t.get("interpolation", "bspline"), t.key("interpolation"), METHODS)
    outside = choice(t.get("outside", "stop"), t.key("outside"), OUTSIDE)
    offset = number(t.get("time_offset", 0.0), t.key("time_offset"))
    return read_grid(path, key=t.key("data"), interpolation=interpolation, outside=outside, time_offset=offset,
                     base_dir=base_dir, **names)


def _check_data_keys(t: Table, uses_data: bool):
    for k in DATA_KEYS[1:]:
        if t.has(k) and not uses_data:
            raise ScenarioError("only applies to gridded data: set data = \"FILE.nc\"", t.key(k))


def read_current(t: Table, base_dir=None):
    """(current field, width or None) from a ``[stream]``-shaped table."""
    width = t.get("width")
    if width is not None:
        width = number(width, t.key("width"), positive=True)
    default = "data" if t.has("data") else "parabolic" if width is not None else "none"
    profile = choice(t.get("profile", default), t.key("profile"), PROFILES)
    if t.has("data") and profile != "data":
        raise ScenarioError(f"gridded data replaces the {profile!r} profile: remove {t.key('profile')} (or set it "
                            "to \"data\")", t.key("data"))
    if profile == "data" and not t.has("data"):
        raise ScenarioError('the "data" profile needs the file: data = "FILE.nc"', t.key("data"))
    _check_data_keys(t, profile == "data")
    cls = PROFILE_FIELDS[profile]
    if profile == "data":
        base = read_data(t, base_dir)
    elif cls is None:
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
            elif required(field) or t.has(field.name):
                kw[field.name] = clean(t.get(field.name, required=True), t.key(field.name))
        try:
            base = cls(**kw)
        except ScenarioError as err:  # the field names "stream.u": this table may be planner.stream
            raise ScenarioError(err.problem, t.key(err.key.split(".")[-1]) if err.key else t.prefix) from None
    # keys that only belong to other profiles are mistakes, not silently ignored
    for k in PROFILE_KEYS:
        if t.has(k) and k not in _profile_keys(cls):
            raise ScenarioError(f"is not used by the {profile!r} profile", t.key(k))
    parts = [base]
    bars = t.get("sandbars", [])
    if not isinstance(bars, list):
        raise ScenarioError("expected an array of tables [[stream.sandbars]]", t.key("sandbars"))
    for i, bar in enumerate(bars):
        b = Table(bar, f"{t.key('sandbars')}[{i}]", SANDBAR_KEYS)
        parts.append(F.Sandbar(**{k: SANDBAR_CHECKS[k](b.get(k, required=True), b.key(k)) for k in SANDBAR_KEYS}))
    current = parts[0] if len(parts) == 1 else F.SumField(tuple(parts))
    return current, width


def read_wind(t: Table, start, base_dir=None) -> F.Wind:
    """The ``[wind]`` table.  ``speed`` and ``direction_deg`` are required (the reference
    wind), except with gridded data, where they default to the data's wind at the start
    at t = 0."""
    uses_data = t.has("data")
    _check_data_keys(t, uses_data)
    exprs = {k: string(t.get(k), t.key(k)) for k in ("speed_expr", "direction_expr") if t.has(k)}
    if uses_data:
        if exprs:
            raise ScenarioError("give the wind as data or as expressions, not both", t.key(next(iter(exprs))))
        grid = read_data(t, base_dir)
        if grid.outside == "stop" and grid.outside_of(start[0], start[1], 0.0):
            raise ScenarioError(f"the start ({start[0]:g}, {start[1]:g}) is outside the wind data "
                                f"{grid.label}: {grid.describe_extent()}", t.key("data"))
        local = F.Wind(field=grid).at(float(start[0]), float(start[1]), 0.0)
        speed = float(local.speed) if not t.has("speed") else number(t.get("speed"), t.key("speed"))
        direction = (float(ca.DM(local.direction)) * 180.0 / ca.pi if not t.has("direction_deg")
                     else number(t.get("direction_deg"), t.key("direction_deg")))
        return F.Wind(float(speed), float(direction), field=grid)
    speed = number(t.get("speed", required=True), t.key("speed"))
    direction = number(t.get("direction_deg", required=True), t.key("direction_deg"))
    return F.Wind(speed, direction, **exprs)


def read_planner(t: Table, base_dir=None):
    """The ``[planner]`` table -> the planner's own current field, or None."""
    if not t.has("stream"):
        return None
    current, _ = read_current(t.table("stream", STREAM_KEYS), base_dir)
    return current


def start_of(mission: Table):
    """The mission's start, read early (the wind's data defaults need it)."""
    return vector2(mission.get("start", required=True), mission.key("start"))
