"""Fuzzing the scenario-file grammar end to end, through the CLI.

Hypothesis writes scenario TOML files over the whole grammar of docs/scenarios.md
(every table and key of apf_ocp/scenario/scenario_file.py, settings.py and hybrid_settings.py), about
half of them valid and the rest with one to three defects: wrong types, negative,
zero, huge, infinite and NaN numbers, unknown and misspelled keys, missing
required keys, keys of another profile / vehicle / obstacle type, bad expression
strings, islands over the start or the goal, goals outside the river, broken
TOML, overrides with bad values, methods that do not fit the vehicle.  Each file
is solved in-process with ``apf_ocp.cli.main(["solve", FILE, "--method", M,
"--quiet", "--json", OUT])`` and must get a clean answer:

* the exit code is 0, 1 or 2, with no traceback and no generic ``failed: ...``
  line (an unexpected exception) on stderr;
* exit 2 is one line ``error: FILE...`` naming the file, and writes no JSON;
* exit 0 or 1 writes a result JSON that parses (strict JSON: no NaN) with a status
  from ``apf_ocp.sim.results.STATUSES``.

The files keep runs short (mission.t_max 1.5-4 s, ocp.nodes 6-10, ocp.starts = 1,
ocp.max_iter <= 50, hybrid.max_iter <= 15, small time budgets), so 500 files take
well under a minute on two cores.  Hostile values never make a valid-but-slow run:
a tiny step is either fine (>= 0.02 s) or beyond the step caps (<= 1e-9 s).
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import tempfile
from collections import Counter

from hypothesis import HealthCheck, given, settings, strategies as st, Phase

from apf_ocp.cli import commands as cli
from apf_ocp.scenario import scenario_file as SF
from apf_ocp.sim.results import STATUSES

INF, NAN = math.inf, math.nan
METHODS = ("apf", "ocp", "continuous", "hybrid")
VEHICLES = ("motorboat", "sailboat", "sailboat_kinematic", "heading_boat")
#: which methods accept which vehicle (docs/scenarios.md#vehicle, #continuous, #hybrid)
FITS = {"motorboat": METHODS, "sailboat": ("apf", "ocp", "hybrid"), "sailboat_kinematic": ("ocp",),
        "heading_boat": ("ocp",)}
PROFILES = ("parabolic", "uniform", "shear", "expression", "none")
#: the keys of every table, as the reader knows them (so new keys are fuzzed too)
TABLE_KEYS = {"stream": SF.STREAM_KEYS, "wind": SF.WIND_KEYS, "vehicle": SF.VEHICLE_KEYS,
              "mission": SF.MISSION_KEYS, "apf": SF.APF_KEYS, "ocp": SF.OCP_KEYS,
              "continuous": SF.CONTINUOUS_KEYS, "hybrid": SF.HYBRID_KEYS}
ARRAY_KEYS = {"obstacles": SF.OBSTACLE_KEYS, "islands": SF.ISLAND_KEYS, "stream.sandbars": SF.SANDBAR_KEYS}


#: in a case's CLI arguments: the --set options after it may be malformed, and their error names
#: ``--set`` rather than the file (docs/scenarios.md#overrides)
SET_SYNTAX = "<malformed --set>"


class Raw(str):
    """A TOML value written as is (dates, hex, ``+inf``, literal strings, ...)."""


# ---------------------------------------------------------------- a small TOML writer

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _string(text: str) -> str:
    out = []
    for ch in text:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(key: str) -> str:
    return key if _BARE.match(key) else _string(key)


def _value(v) -> str:
    if isinstance(v, Raw):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _array_of_tables(v) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def _table(path: list, data: dict, lines: list) -> None:
    """Scalars first, then sub-tables, then arrays of tables (inline below those)."""
    for k, v in data.items():
        if not isinstance(v, dict) and not _array_of_tables(v):
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append("")
            lines.append("[" + ".".join(_key(p) for p in path + [k]) + "]")
            _table(path + [k], v, lines)
    for k, v in data.items():
        if _array_of_tables(v):
            for item in v:
                lines.append("")
                lines.append("[[" + ".".join(_key(p) for p in path + [k]) + "]]")
                _table(path + [k], item, lines)


def dump(doc: dict) -> str:
    lines: list = []
    _table([], doc, lines)
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- values

def num(lo, hi, ints=True):
    """A number in [lo, hi]: mostly a float, sometimes an integer (both are accepted)."""
    floats = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    if ints and math.ceil(lo) <= math.floor(hi):
        return st.one_of(floats, floats, floats, st.integers(math.ceil(lo), math.floor(hi)))
    return floats


#: values that are wrong for most keys (and, where they are right, quick to run)
HOSTILE = [-1, -1.5, 0, 0.0, -0.0, 2.5, 1e13, 1e300, -1e300, INF, -INF, NAN, 10 ** 30, -(10 ** 30), 10 ** 400,
           1e-12, 1e-300, 5e-324, True, False, "", "abc", "inf", "nan", "none", "full", [], [1.0],
           [1.0, 2.0, 3.0], [[1, 2], [3]], ["a", "b"], {}, {"a": 1}, [NAN, 0.0], [INF, 1.0], [True, 0],
           [[NAN, 0], [0, 1]], [[1, 2], [3, 4]], [[-1, 0], [0, 1]], [[1, 2], [2, 1]], [[1e300, 0], [0, 1e300]],
           Raw("1979-05-27T07:32:00Z"), Raw("1979-05-27"), Raw("07:32:00"), Raw("0x1F"), Raw("0o17"),
           Raw("1_000"), Raw("+inf"), Raw("-nan"), Raw("'literal'"), Raw('"""multi\nline"""'), Raw("1e400"),
           Raw("-1e400"), Raw("9223372036854775807"), Raw("[[1.0, 0.0], [0.0]]"), Raw("{x = {y = 1}}")]
#: random numbers, but none that is valid and slow somewhere: a t_max of 1e5 s, an apf.dt of 1e-5 s
#: (the hybrid's APF fallback steps at apf.dt; see test_fuzz_findings)
hostile = st.sampled_from(HOSTILE) | st.text(max_size=8) | st.integers(-50, 50) | st.integers(min_value=10 ** 12) \
    | st.floats(-50, 50).filter(lambda f: not 1e-12 < abs(f) < 1e-3) | st.floats(min_value=1e12) \
    | st.floats(max_value=-1e12) | st.sampled_from([NAN, INF, -INF])

VALID_EXPRESSIONS = ["0", "0.5", "-0.3", "0.01*y", "0.2*sin(x/20)", "0.5*cos(y/30) + 0.1", " +0.1 ",
                     "-0.3*exp(-((x - 50)**2 + (y - 50)**2)/1800)*(y - 50)/30", "hypot(x, y)/1000",
                     "min(x, y)/100", "max(0.1, y/200)", "atan2(y, x)/10", "tanh(y - 20)", "pi/10", "e/10",
                     "abs(x - 80)/100", "fabs(y)/100", "2e-1*y/(1 + y*y)", "sinh(y/100)", "cosh(x/100) - 1",
                     "asin(0.5)", "acos(0.5)", "atan(x)", "sqrt(x*x + 1)/100", "log(1 + y*y)/10", "y**2/1e4"]
#: valid strings whose current is singular, NaN or huge somewhere (a run may diverge: never a crash)
SINGULAR_EXPRESSIONS = ["log(x)", "sqrt(y - 1)", "1/(x - 80)", "1/y", "exp(x)", "x**y", "y**-1", "asin(y)",
                        "acos(x)", "log(0*x)", "1e308*y*y", "tan(y)", "cosh(x)", "x/0*0", "0/x", "1e12*x",
                        "exp(exp(y))", "log(-y)", "sqrt(-1 - y*y)", "x**0.5 - y**0.5", "1/hypot(x - 80, y)"]
BAD_EXPRESSIONS = ["x^2", "z*2", "np.sin(x)", "10**10**10", "1/0", "(-8)**0.5", "x < 5", "x if y else 0",
                   "x and y", "x % 2", "x // 2", "sin(x, y)", "atan2(x)", "hypot(x)", "'a'", "True", "x[0]",
                   "sin(x=1)", "", " ", "(", "x +", "lambda: 0", "__import__('os')", "1e308*10", "x" * 2001,
                   "é", "sin", "pi()", "f(x)", "x y", "x;y", "\n", "[x]", "{x}", "x.real", "-", "()",
                   "e**1000", "max(x)", "min(x, y, 1)", "abs()", "None", "nan", "inf", "x = 1", "*x",
                   "not x", "~x", "x @ y", "f'{x}'", "(x := 1)", "[x for x in y]", "x << 1", "+" * 3000,
                   "(" * 200 + "x" + ")" * 200, "-" * 500 + "x", "1" * 400, "0" * 400 + "1", "\x00",
                   "sin(x)\ncos(y)", "#x", "x # comment", "\\", "1e-400*x", "9" * 310 + ".0"]
expression = st.sampled_from(VALID_EXPRESSIONS) | st.sampled_from(SINGULAR_EXPRESSIONS)
bad_expression = st.sampled_from(BAD_EXPRESSIONS) | st.text(
    alphabet=st.sampled_from(list("xye0123456789.+-*/() ,^%<>=abcinostp_[]'\"")), max_size=20)
knowledge = st.sampled_from(["none", "full"]) | num(0.0, 10.0)
matrix = st.one_of(num(0.0, 1.0), st.tuples(num(0.0, 1.0), num(-0.1, 0.1), num(0.0, 1.0)).map(
    lambda t: [[t[0] + abs(t[1]), t[1]], [t[1], t[2] + abs(t[1])]]))


def pick(draw, options: dict, p: float = 0.5) -> dict:
    """Each optional key of ``options`` (key -> strategy) with probability ``p``."""
    return {k: draw(s) for k, s in options.items() if draw(st.floats(0, 1)) < p}


# ---------------------------------------------------------------- a valid scenario

def _outside(center, start, goal, reach):
    return all(math.dist(center, p) > reach for p in (start, goal))


@st.composite
def valid_doc(draw):
    """A valid scenario (as a dict) and a method that fits its vehicle."""
    method = draw(st.sampled_from(METHODS))
    vtype = draw(st.sampled_from([v for v in VEHICLES if method in FITS[v]]))
    profile = draw(st.sampled_from(PROFILES + (None,)))  # None: the default profile
    solvers = {table: draw(st.sampled_from(["ipopt", "ipopt", "fatrop", "sqpmethod", None])) for table in ("ocp", "hybrid")}
    fatrop = "fatrop" in solvers.values()
    banks = profile == "parabolic" or (profile is None and draw(st.booleans())) or (
        profile is not None and draw(st.floats(0, 1)) < 0.4)
    width = draw(num(10.0, 300.0)) if banks else None
    stream: dict = {}
    if profile is not None:
        stream["profile"] = profile
    if width is not None:
        stream["width"] = width
    kind = profile or ("parabolic" if width is not None else "none")
    if kind == "parabolic":
        stream["u_max"] = draw(num(0.0, 10.0))
    elif kind == "uniform":
        stream.update(pick(draw, {"u": num(-2.0, 2.0), "v": num(-1.0, 1.0)}))
    elif kind == "shear":
        stream.update(pick(draw, {"u0": num(-2.0, 2.0), "rate": num(-0.05, 0.05)}))
    elif kind == "expression":  # fatrop never returns from a NaN or Inf current: see test_fuzz_findings
        exprs = st.sampled_from(VALID_EXPRESSIONS) if fatrop else expression
        stream.update(pick(draw, {"u": exprs, "v": exprs}, p=0.7))
    bars = draw(st.lists(st.fixed_dictionaries({"xc": num(-50.0, 250.0), "yc": num(-50.0, 250.0),
                                                "sigma_x": num(1.0, 50.0), "sigma_y": num(1.0, 50.0),
                                                "u_max": num(-3.0, 3.0)}), max_size=3))
    if bars or draw(st.floats(0, 1)) < 0.1:
        stream["sandbars"] = bars
    doc: dict = {}
    if draw(st.booleans()):
        doc["name"] = draw(st.text(max_size=12))
    if draw(st.floats(0, 1)) < 0.3:
        doc["description"] = draw(st.text(max_size=30))
    if stream or draw(st.booleans()):
        doc["stream"] = stream
    if vtype in ("sailboat", "sailboat_kinematic") or draw(st.floats(0, 1)) < 0.3:
        speed = num(0.5, 15.0) if method == "hybrid" else st.just(0) | num(0.0, 15.0)
        doc["wind"] = {"speed": draw(speed), "direction_deg": draw(num(-360.0, 360.0))}

    vehicle = {"type": vtype}
    if vtype == "motorboat":
        accel = st.sampled_from([INF]) if method == "apf" else num(0.3, 3.0)
        vehicle.update(pick(draw, {"accel_max": accel | num(0.3, 3.0)}, p=0.8 if method != "ocp" else 1.0))
    elif vtype == "sailboat":  # the hybrid plans a sailboat over its whole push circle: +-90 deg, wind
        half = st.sampled_from([90, 90.0]) if method == "hybrid" else num(1.0, 180.0) | st.just(90.0)
        vehicle.update(pick(draw, {"drag_max": num(0.0, 3.0), "sail_half_range_deg": half}))
    elif vtype == "sailboat_kinematic":
        vehicle.update(pick(draw, {"sail_half_range_deg": num(1.0, 180.0)}))
    else:
        vehicle["speed"] = draw(num(0.2, 5.0))
    doc["vehicle"] = vehicle

    # the start and the goal: inside the banks, apart, at another y for finish = "line"
    finish = draw(st.sampled_from(["line", "goal", None]))
    lo, hi = (0.0, width) if width is not None else (-100.0, 100.0)
    sy = draw(st.sampled_from([lo, hi]) | num(lo, hi))
    sx = draw(num(-100.0, 200.0))
    if draw(st.booleans()):  # near: a short run may arrive
        gx = sx + draw(num(-3.0, 3.0))
        gy = min(max(sy + draw(st.sampled_from([-1, 1])) * draw(num(0.5, 4.0)), lo), hi)
    else:
        gx, gy = draw(num(-100.0, 200.0)), draw(st.sampled_from([lo, hi]) | num(lo, hi))
    if gy == sy:
        gy = lo if sy != lo else hi
        if gy == sy:  # a river narrower than a float step: use finish = "goal"
            finish, gx = "goal", sx + 1.0
    if finish != "line" and (gx, gy) == (sx, sy):
        gx = sx + 1.0
    start, goal = [sx, sy], [gx, gy]
    mission = {"start": start, "goal": goal, "t_max": draw(num(1.5, 4.0))}
    if finish is not None:
        mission["finish"] = finish
    mission.update(pick(draw, {"start_velocity": st.lists(num(-2.0, 2.0), min_size=2, max_size=2),
                               "goal_velocity": st.lists(num(-1.0, 1.0), min_size=2, max_size=2),
                               "finish_tol": num(0.01, 2.0), "goal_tol": num(0.1, 5.0), "speed_tol": num(0.1, 2.0),
                               "max_speed": num(5.0, 2000.0)}, p=0.3))
    doc["mission"] = mission

    obstacles = []
    for _ in range(draw(st.integers(0, 2))):
        otype = draw(st.sampled_from(["ellipse", "exponential", "inverse_distance", None]))
        ob = {"xc": draw(num(-50.0, 250.0)), "yc": draw(num(-50.0, 250.0))}
        if otype is not None:
            ob["type"] = otype
        if otype in ("ellipse", None):
            ob["radius"] = draw(st.just(0) | num(0.5, 20.0))
            ob.update(pick(draw, {"mu": num(0.0, 1.0), "about_origin": st.booleans()}))
        elif otype == "exponential":
            ob.update(pick(draw, {"lambda": num(0.0, 50.0), "N": matrix, "sigma": num(1.0, 500.0)}))
        else:
            ob.update(pick(draw, {"lambda": num(0.0, 50.0), "eps": num(0.0, 5.0)}))
        obstacles.append(ob)
    if obstacles or draw(st.floats(0, 1)) < 0.05:
        doc["obstacles"] = obstacles

    islands = []
    for _ in range(draw(st.integers(0, 2))):
        t = draw(st.floats(0.2, 0.8))
        center = [sx + t * (gx - sx) + draw(num(-20.0, 20.0)), sy + t * (gy - sy) + draw(num(-20.0, 20.0))]
        if draw(st.booleans()):
            r = draw(num(0.5, 15.0))
            if _outside(center, start, goal, r + 1.0):
                islands.append({"center": center, "radius": r})
        else:
            axes = [draw(num(0.5, 15.0)), draw(num(0.5, 15.0))]
            if _outside(center, start, goal, max(axes) + 1.0):
                isl = {"center": center, "semi_axes": axes}
                isl.update(pick(draw, {"angle_deg": num(-360.0, 360.0)}))
                islands.append(isl)
    if islands or draw(st.floats(0, 1)) < 0.05:
        doc["islands"] = islands

    apf = pick(draw, {
        "attractive": st.sampled_from(["quadratic", "gaussian", "harmonic"]), "Q": matrix,
        "gain": num(0.1, 200.0), "dt": num(0.02, 0.5), "saturate": st.booleans(), "threshold_deg": num(0.0, 180.0),
        "current_knowledge": knowledge, "gaussian_lambda": num(1.0, 500.0),
        "gaussian_sigma": st.lists(num(1.0, 300.0), min_size=2, max_size=2), "harmonic_lambda": num(0.1, 50.0),
        "harmonic_uniform_speed": num(-2.0, 2.0), "harmonic_uniform_angle_deg": num(-360.0, 360.0),
        "sail_solve": st.sampled_from(["delta_v", "thesis"]), "use_drag": st.booleans(),
        "stall_speed": num(0.0, 1.0), "stall_window": st.integers(2, 50) | st.sampled_from([2.0, 20.0]),
        "escape": st.booleans(), "escape_speed": num(0.1, 3.0), "island_weight": num(0.0, 5.0),
        "island_range": num(1.0, 60.0)}, p=0.25)
    if apf or draw(st.booleans()):
        doc["apf"] = apf

    # settings that keep the runs short are always in the file
    guess = ["auto", "line"] + (["apf"] if vtype in ("motorboat", "sailboat") else [])
    ocp = {"nodes": draw(st.integers(6, 10) | st.sampled_from([6.0, 8.0])), "starts": 1,
           "max_iter": draw(st.integers(5, 50))}
    discretizations = ["rk4"] + (["thesis"] if kind == "parabolic" and vtype in ("motorboat", "sailboat") else [])
    ocp.update(pick(draw, {
        "discretization": st.sampled_from(discretizations), "substeps": st.integers(1, 3),
        "knows_current": st.booleans() | knowledge, "initial_guess": st.sampled_from(guess),
        "banks": st.booleans(), "t_f_guess": num(0.0, 100.0), "t_f_max": num(1.0, 300.0), "tol": num(1e-8, 1e-2),
        "free_final_x": st.booleans()}, p=0.3))
    if solvers["ocp"]:
        ocp["solver"] = solvers["ocp"]
    doc["ocp"] = ocp
    if draw(st.booleans()):
        doc["continuous"] = pick(draw, {"kd": num(0.1, 10.0), "Q": matrix, "dt": num(0.02, 0.5),
                                        "current_knowledge": knowledge, "saturate": st.booleans()}, p=0.4)
    dt = draw(st.sampled_from([0.25, 0.5, 0.1]))
    step = dt * draw(st.integers(1, 3))
    horizon = step * draw(st.integers(1, 3))
    hybrid = {"max_iter": draw(st.integers(1, 15)), "time_budget_s": draw(num(0.05, 0.3, ints=False))}
    if draw(st.booleans()):
        hybrid.update({"horizon": horizon, "step": step, "dt": dt})
    hybrid.update(pick(draw, {
        "formulation": st.sampled_from(["sound", "thesis"] if vtype == "motorboat" and kind == "parabolic"
                                       else ["sound"]),
        "current_knowledge": knowledge, "gain": num(0.1, 200.0), "brake_margin": num(0.05, 1.0),
        "velocity_weight": num(0.0, 5.0), "progress_weight": num(0.0, 5.0), "thesis_dv_max": num(0.05, 2.0)}, p=0.3))
    if solvers["hybrid"]:
        hybrid["solver"] = solvers["hybrid"]
    # the default terminal (time_to_go) builds a field and a capture OCP per file: a quarter of the
    # files keep it, so the 500 stay within minutes; fatrop among them (its terminal rows are scaled
    # into (-1, 1), terminal.stop_row: unscaled, their Jacobian entries of 1e6 off a field's cliff kept
    # fatrop 1.1.8 inside one iteration's inertia correction, and the run never returned)
    if draw(st.floats(0, 1)) < 0.75:
        hybrid["terminal"] = "apf"
    doc["hybrid"] = hybrid
    return doc, method


# ---------------------------------------------------------------- defects

def _tables(doc):
    """(location, table dict) of every table in the document, the array elements included."""
    out = [("", doc)]
    for name, value in doc.items():
        if isinstance(value, dict):
            out.append((name, value))
            for sub, v in value.items():
                if isinstance(v, list):
                    out += [(f"{name}.{sub}", x) for x in v if isinstance(x, dict)]
        elif isinstance(value, list):
            out += [(name, x) for x in value if isinstance(x, dict)]
    return out


def _known(location: str) -> tuple:
    return TABLE_KEYS.get(location) or ARRAY_KEYS.get(location) or SF.TOP_KEYS


def misspell(draw, key: str) -> str:
    kind = draw(st.sampled_from(["drop", "swap", "insert", "case", "suffix", "other"]))
    if kind == "drop" and len(key) > 1:
        i = draw(st.integers(0, len(key) - 1))
        return key[:i] + key[i + 1:]
    if kind == "swap" and len(key) > 1:
        i = draw(st.integers(0, len(key) - 2))
        return key[:i] + key[i + 1] + key[i] + key[i + 2:]
    if kind == "insert":
        i = draw(st.integers(0, len(key)))
        return key[:i] + draw(st.sampled_from("aeiouxs_ ")) + key[i:]
    if kind == "case":
        return key.upper() if key != key.upper() else key.lower() + "x"
    if kind == "suffix":
        return key + draw(st.sampled_from(["s", "_deg", "_max", "2", " "]))
    return draw(st.text(min_size=1, max_size=10))


@st.composite
def defect(draw, doc, method):
    """Damage ``doc`` in place; returns (extra CLI arguments, raw file bytes or None, method)."""
    kind = draw(st.sampled_from(["hostile"] * 6 + ["misspell"] * 2 + ["delete"] * 2 + [
        "expression", "geometry", "geometry", "cross", "container", "island", "hybrid_timing", "file",
        "override", "override_path", "mismatch"]))
    tables = _tables(doc)
    if kind in ("hostile", "override"):
        loc, table = draw(st.sampled_from(tables))
        known = _known(loc)
        key = draw(st.sampled_from(sorted(set(known) | set(table))))
        value = draw(hostile)
        if kind == "override" and loc in TABLE_KEYS | {"": ()}:
            return [f"--set={key if not loc else loc + '.' + key}={_value(value)}"], None, method
        table[key] = value
    elif kind == "misspell":
        loc, table = draw(st.sampled_from(tables))
        if table:
            key = draw(st.sampled_from(sorted(table)))
            table[misspell(draw, key)] = table.pop(key)
        else:
            table[misspell(draw, draw(st.sampled_from(_known(loc))))] = 1.0
    elif kind == "delete":
        loc, table = draw(st.sampled_from(tables))
        if table:
            del table[draw(st.sampled_from(sorted(table)))]
    elif kind == "expression":
        stream = doc.setdefault("stream", {}) if isinstance(doc.get("stream", {}), dict) else {}
        for k in ("u_max", "u0", "rate"):
            stream.pop(k, None)
        stream["profile"] = "expression"
        stream[draw(st.sampled_from(["u", "v"]))] = draw(bad_expression | hostile)
        for table in ("ocp", "hybrid"):  # a random string may be a valid, singular current: no fatrop
            if isinstance(doc.get(table), dict) and doc[table].get("solver") == "fatrop":
                doc[table]["solver"] = "ipopt"
    elif kind == "geometry":
        _geometry(draw, doc)
    elif kind == "cross":
        loc, others = draw(st.sampled_from([("stream", SF.PROFILE_KEYS), ("vehicle", SF.VEHICLE_KEYS[1:]),
                                            ("obstacles", SF.OBSTACLE_KEYS[1:])]))
        if loc == "obstacles":
            target = doc.setdefault("obstacles", [])
            if not isinstance(target, list):
                return [], None, method
            if not target:
                target.append({"xc": 1.0, "yc": 1.0, "radius": 1.0})
            target = draw(st.sampled_from(target))
        else:
            target = doc.setdefault(loc, {})
        if isinstance(target, dict):
            target[draw(st.sampled_from(others))] = draw(st.sampled_from([1.0, 0.5, "0.1*y"]))
    elif kind == "container":
        where = draw(st.sampled_from(["stream", "wind", "vehicle", "mission", "apf", "ocp", "continuous",
                                      "hybrid", "obstacles", "islands", "sandbars", "element"]))
        bad = draw(st.sampled_from([5, "table", [], [1, 2], True, {}, [{}], [[]], {"a": {}}]))
        if where == "sandbars":
            doc.setdefault("stream", {"profile": "none"}) if isinstance(doc.get("stream", {}), dict) else None
            if isinstance(doc.get("stream"), dict):
                doc["stream"]["sandbars"] = bad
        elif where == "element":
            doc[draw(st.sampled_from(["obstacles", "islands"]))] = [bad] if not isinstance(bad, list) else bad
        else:
            doc[where] = bad
    elif kind == "island":
        mission = doc.get("mission", {})
        center = mission.get("goal", [0.0, 0.0]) if isinstance(mission, dict) else [0.0, 0.0]
        isl = draw(st.sampled_from([{"center": [1.0, 1.0], "radius": 2.0, "semi_axes": [1.0, 2.0]},
                                    {"center": [1.0, 1.0]}, {"radius": 1.0},
                                    {"center": [1.0, 1.0], "radius": 2.0, "angle_deg": 30.0},
                                    {"center": [1.0, 1.0], "semi_axes": [1.0]},
                                    {"center": [1.0, 1.0], "semi_axes": [0.0, 1.0]},
                                    {"center": center, "radius": draw(hostile)},
                                    {"center": center, "semi_axes": [draw(hostile), 1.0]},
                                    {"center": center, "semi_axes": [1.0, 1.0], "angle_deg": draw(hostile)},
                                    {"center": draw(hostile), "radius": 1.0}]))
        if not isinstance(doc.get("islands"), list):
            doc["islands"] = []
        doc["islands"].append(isl)
    elif kind == "hybrid_timing":
        doc["hybrid"] = dict(doc.get("hybrid", {}) if isinstance(doc.get("hybrid"), dict) else {},
                             **draw(st.sampled_from([{"step": 3.0}, {"dt": 0.75}, {"dt": 0.3}, {"horizon": 1e4},
                                                     {"horizon": 1e4 + 1}, {"horizon": 1.0, "step": 0.5, "dt": 0.3},
                                                     {"horizon": 2.0, "step": 0.7, "dt": 0.1},
                                                     {"horizon": 600.0, "step": 0.5, "dt": 0.25},
                                                     {"horizon": 1e-9, "step": 1e-9, "dt": 1e-9}])))
    elif kind == "file":
        text = dump(doc).encode()
        raw = draw(st.sampled_from([
            b"", b"\xef\xbb\xbf" + text, text[: draw(st.integers(0, max(0, len(text) - 1)))], b"\xff\xfe" + text,
            text + b"\n[vehicle]\ntype = \"motorboat\"\n", text + b"\nname = 1 2\n", b"= 1\n" + text,
            text.replace(b"[mission]", b"[mission"), text + b"\n\x00\n", b"[stream]\nwidth = 1\nwidth = 2\n",
            b"\xc3\x28" + text, text.replace(b"=", b":", 1)]))
        return [], raw, method
    elif kind == "override_path":  # a path through a non-table, or a new table
        return [SET_SYNTAX, draw(st.sampled_from(["--set=obstacles.x=1", "--set=stream.width.x=1", "--set=mission.start.0=1",
                                      "--set=nokey", "--set==1", "--set=a..b=1", "--set=wind.speed=5",
                                      "--set=stream.sandbars=[{xc=1}]", "--set=islands=[{center=[0,0]}]",
                                      "--set=mission.t_max=-1", "--set=ocp.nodes=1e400"]))], None, method
    else:  # a method or a setting that does not fit the vehicle or the stream
        vehicle = doc.get("vehicle")
        others = [m for m in METHODS if isinstance(vehicle, dict) and m not in FITS.get(vehicle.get("type"), ())]
        choice = draw(st.sampled_from(["method", "thesis", "guess", "formulation", "inf"]))
        if choice == "method" and others:
            method = draw(st.sampled_from(others))
        elif isinstance(doc.get("ocp"), dict) and choice == "thesis":
            doc["ocp"]["discretization"] = "thesis"
            method = "ocp"
        elif isinstance(doc.get("ocp"), dict) and choice == "guess":
            doc["ocp"]["initial_guess"] = "apf"
            method = "ocp"
        elif isinstance(doc.get("hybrid"), dict) and choice == "formulation":
            doc["hybrid"]["formulation"] = "thesis"
            method = "hybrid"
        elif isinstance(vehicle, dict) and vehicle.get("type") == "motorboat":
            vehicle["accel_max"] = INF
            method = draw(st.sampled_from(["ocp", "hybrid", "continuous"]))
    return [], None, method


def _geometry(draw, doc):
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("start"), list) \
            or not isinstance(mission.get("goal"), list) or len(mission["goal"]) != 2:
        return
    stream = doc.get("stream") if isinstance(doc.get("stream"), dict) else {}
    width = stream.get("width") if isinstance(stream.get("width"), (int, float)) else None
    start, goal = mission["start"], mission["goal"]
    what = draw(st.sampled_from(["island_start", "island_goal", "ellipse_goal", "goal_out", "start_out", "same",
                                 "same_y", "bar_radius"]))
    if what in ("island_start", "island_goal"):
        point = start if what == "island_start" else goal
        doc["islands"] = [{"center": [point[0] + 0.1, point[1] - 0.1], "radius": draw(num(0.5, 50.0))}]
    elif what == "ellipse_goal":
        doc["islands"] = [{"center": list(goal), "semi_axes": [draw(num(0.5, 5.0)), 0.2],
                           "angle_deg": draw(num(-180.0, 180.0))}]
    elif what == "goal_out":
        top = width if width is not None else 100.0
        mission["goal"] = [goal[0], draw(st.sampled_from([-1e-9, -1.0, top + 1e-6, top * 2 + 1, -1e12]))]
        if width is None:
            doc.setdefault("stream", {})
            if isinstance(doc["stream"], dict):
                doc["stream"]["width"] = 50.0
    elif what == "start_out":
        mission["start"] = [start[0], draw(st.sampled_from([-0.5, (width or 10.0) + 0.5]))]
        if width is None and isinstance(doc.get("stream"), dict):
            doc["stream"]["width"] = 10.0
    elif what == "same":
        mission["goal"] = list(start)
    elif what == "same_y":
        mission["goal"] = [goal[0] + 1.0, start[1]]
        mission["finish"] = "line"
    else:  # an obstacle with its circle through the start: the potential is singular there
        doc["obstacles"] = [{"xc": start[0], "yc": start[1] + 5.0, "radius": 5.0}]


@st.composite
def fuzz_case(draw):
    """(file bytes, method, extra CLI args, is the file meant to be valid)."""
    doc, method = draw(valid_doc())
    extra, raw = [], None
    valid = draw(st.booleans())
    if not valid:
        for _ in range(draw(st.integers(1, 3))):
            more, raw, method = draw(defect(doc, method))
            extra += more
            if raw is not None:
                break
    return (raw if raw is not None else dump(doc).encode()), method, extra, valid


# ---------------------------------------------------------------- the property

def run_case(data: bytes, method: str, extra: list):
    """Solve one file through the CLI; returns (exit code, stderr, path, result JSON or None)."""
    with tempfile.TemporaryDirectory(prefix="apf-ocp-fuzz-") as folder:
        path = os.path.join(folder, "case.toml")
        out = os.path.join(folder, "out.json")
        with open(path, "wb") as fh:
            fh.write(data)
        err, std = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            code = cli.main(["solve", path, "--method", method, "--quiet", "--json", out,
                             *(a for a in extra if a != SET_SYNTAX)])
        result = None
        if os.path.exists(out):
            with open(out) as fh:
                text = fh.read()
            result = json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(f"JSON has {c}")))
        return code, err.getvalue(), path, result


def check_case(data: bytes, method: str, extra: list) -> int:
    code, err, path, result = run_case(data, method, extra)
    where = f"method {method} {extra}\n--- file ---\n{data.decode('utf-8', 'replace')}\n--- stderr ---\n{err}"
    assert code in (0, 1, 2), f"exit code {code!r}; {where}"
    assert "Traceback" not in err, where
    assert not any(line.startswith("failed:") for line in err.splitlines()), where
    if code == 2:
        lines = [line for line in err.split("\n") if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), where
        named = path in lines[0] or (SET_SYNTAX in extra and lines[0].startswith("error: --set: "))
        assert named, f"the error does not name the file; {where}"
        assert result is None, f"exit 2 wrote a result; {where}"
    else:
        assert result is not None, f"exit {code} wrote no JSON; {where}"
        assert result.get("status") in STATUSES, f"status {result.get('status')!r}; {where}"
        assert (code == 0) == (result["status"] == "converged"), f"exit {code}, status {result['status']}; {where}"
    return code


def test_fuzzed_scenario_files_get_a_clean_answer():
    codes: Counter = Counter()

    @settings(max_examples=500, deadline=None, derandomize=True, database=None, phases=[Phase.generate],
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.filter_too_much, HealthCheck.large_base_example])
    @given(case=fuzz_case())
    def check(case):
        data, method, extra, valid = case
        codes[check_case(data, method, extra), valid] += 1

    check()
    runs = sum(codes.values())
    solved = sum(n for (code, _), n in codes.items() if code != 2)
    assert runs >= 500, codes
    # the mostly-valid files matter most: a good share must get past the checks and run
    assert solved >= 0.3 * runs, codes
