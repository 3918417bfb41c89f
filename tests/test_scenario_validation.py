"""Scenario validation: every bad input is a ScenarioError naming the file and the key;
random mutations of the thesis files never raise anything else."""
from __future__ import annotations

import copy
import math

import pytest
from hypothesis import given, note, settings, strategies as st

import apf_ocp
from apf_ocp import ScenarioError
from apf_ocp.scenario.scenario_file import (APF_KEYS, MISSION_KEYS, OBSTACLE_KEYS, SANDBAR_KEYS, STREAM_KEYS, TOP_KEYS,
                                            VEHICLE_KEYS, WIND_KEYS)
from apf_ocp.world.vehicles import Motorboat, Sailboat

from conftest import MOTORBOAT_TOML, NO_SHRINK, SAILBOAT_TOML, THESIS_FILES, load_toml

M, S = str(MOTORBOAT_TOML), str(SAILBOAT_TOML)


def _raises(path, overrides, key, *fragments):
    with pytest.raises(ScenarioError) as info:
        apf_ocp.load_scenario(path, overrides)
    text = str(info.value)
    assert str(path) in text, text
    if key is not None:
        assert key in text, text
        assert info.value.key == key
    for fragment in fragments:
        assert fragment in text, text
    return info.value


# ------------------------------------------------------------------ the thesis files themselves

@pytest.mark.parametrize("path", THESIS_FILES)
def test_thesis_files_load(path):
    sc = apf_ocp.load_scenario(path)
    data = load_toml(path)
    assert sc.name == data["name"]
    assert sc.start == tuple(data["mission"]["start"]) and sc.goal == tuple(data["mission"]["goal"])
    assert sc.width == data["stream"]["width"]
    assert sc.source == str(path)


def test_loaded_values(sailboat_data):
    sc = apf_ocp.scenario_from_dict(sailboat_data)
    assert isinstance(sc.vehicle, Sailboat)
    assert sc.vehicle.drag_max == 2.0 and sc.vehicle.sail_half_range_deg == 90.0
    assert sc.wind.speed == 10.0 and sc.wind.direction_deg == 130.0
    assert sc.apf.gain == 1.0 and sc.apf.sail_solve == "thesis" and sc.apf.knowledge_scale == 0.0
    parts = sc.current.parts
    assert isinstance(parts[0], apf_ocp.ParabolicStream) and parts[0].u_max == 10.0
    assert [(b.xc, b.yc, b.sigma_x, b.sigma_y, b.u_max) for b in parts[1:]] == [
        (80.0, 40.0, 20.0, 10.0, 2.0), (100.0, 90.0, 30.0, 15.0, 2.5), (100.0, 140.0, 30.0, 10.0, 1.0)]


def test_overrides_take_effect():
    sc = apf_ocp.load_scenario(M, ["stream.u_max=0", "apf.saturate=false", "vehicle.accel_max=2.5",
                                   "mission.start=[70, 10]"])
    assert sc.current.u_max == 0.0 and sc.apf.saturate is False
    assert sc.vehicle.accel_max == 2.5 and sc.start == (70.0, 10.0)
    sc = apf_ocp.load_scenario(M, {"apf.gain": 3.0})
    assert sc.apf.gain == 3.0


# ------------------------------------------------------------------ specific errors

def test_negative_width():
    _raises(M, ["stream.width=-5"], "stream.width", "positive")


def test_zero_sigma():
    _raises(S, ["stream.sandbars=[{xc = 1, yc = 2, sigma_x = 0.0, sigma_y = 1, u_max = 1}]"],
            "stream.sandbars[0].sigma_x", "positive")


def test_zero_sigma_in_file(tmp_path):
    text = SAILBOAT_TOML.read_text().replace("sigma_y = 15.0", "sigma_y = 0.0")
    path = tmp_path / "bad_sigma.toml"
    path.write_text(text)
    _raises(path, None, "stream.sandbars[1].sigma_y", "positive")


def test_start_outside_the_stream():
    _raises(M, ["mission.start=[80, -1]"], "mission.start", "outside the stream")
    _raises(M, ["mission.goal=[120, 250]"], "mission.goal", "outside the stream")


def test_misspelt_key_suggests_the_right_one():
    _raises(M, ["stream.u_mx=3"], "stream.u_mx", "did you mean", "'u_max'")
    _raises(M, ["apf.gian=3"], "apf.gian", "did you mean", "'gain'")


def test_misspelt_key_in_file(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text(MOTORBOAT_TOML.read_text().replace("accel_max = 1.0", "acel_max = 1.0"))
    _raises(path, None, "vehicle.acel_max", "did you mean", "'accel_max'")


def test_unknown_vehicle_type():
    _raises(M, ["vehicle.type='motorbot'"], "vehicle.type", "unknown value", "did you mean 'motorboat'")


def test_non_numeric_override():
    _raises(M, ["stream.u_max=abc"], "stream.u_max", "expected a number")


def test_override_into_unknown_key():
    _raises(M, ["stream.foo=1"], "stream.foo", "unknown key")
    _raises(M, ["nosuch.key=1"], "nosuch", "unknown key")


def test_bool_where_number_expected():
    _raises(M, ["stream.u_max=true"], "stream.u_max", "expected a number")
    _raises(M, ["apf.gain=false"], "apf.gain", "expected a number")


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "+inf"])
def test_nan_and_inf_rejected(value):
    _raises(M, [f"stream.u_max={value}"], "stream.u_max", "finite")
    _raises(M, [f"mission.start=[{value}, 0]"], "mission.start[0]", "finite")


def test_accel_max_may_be_infinite_but_not_nan():
    assert math.isinf(apf_ocp.load_scenario(M, ["vehicle.accel_max=inf"]).vehicle.accel_max)
    _raises(M, ["vehicle.accel_max=nan"], "vehicle.accel_max", "finite")


def test_setting_of_another_vehicle():
    _raises(M, ["vehicle.drag_max=1"], "vehicle.drag_max", "not a setting of a motorboat")


def test_sailboat_needs_wind(sailboat_data):
    data = copy.deepcopy(sailboat_data)
    del data["wind"]
    with pytest.raises(ScenarioError) as info:
        apf_ocp.scenario_from_dict(data, source="sail.toml")
    assert "sail.toml" in str(info.value) and "wind" in str(info.value)


def test_missing_required_key(motorboat_data):
    data = copy.deepcopy(motorboat_data)
    del data["mission"]["goal"]
    with pytest.raises(ScenarioError) as info:
        apf_ocp.scenario_from_dict(data, source="m.toml")
    assert str(info.value).startswith("m.toml: mission.goal: ")


def test_toml_syntax_error(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "x"\n[stream\nwidth = 200\n')
    err = _raises(path, None, None, "TOML syntax error")
    assert err.source == str(path)


def test_binary_file(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00name = 1\x80")
    _raises(path, None, None)


def test_missing_file(tmp_path):
    path = tmp_path / "does_not_exist.toml"
    _raises(path, None, None, "no such file")


def test_directory_is_not_a_file(tmp_path):
    _raises(tmp_path, None, None, "directory")


def test_python_api_validation():
    with pytest.raises(ScenarioError, match="apf.gain"):
        apf_ocp.APFSettings(gain=0.0)
    with pytest.raises(ScenarioError, match="apf.attractive.*did you mean 'gaussian'"):
        apf_ocp.APFSettings(attractive="gausian")
    with pytest.raises(ScenarioError, match="mission.t_max"):
        apf_ocp.Mission(t_max=-1.0)
    with pytest.raises(ScenarioError, match="apf.Q.*symmetric"):
        apf_ocp.APFSettings(Q=((1.0, 0.5), (0.0, 1.0)))
    with pytest.raises(ScenarioError, match="<python>: mission.start"):
        apf_ocp.Scenario(name="s", current=apf_ocp.ParabolicStream(100.0, 1.0), vehicle=Motorboat(),
                         start=(0.0, 120.0), goal=(0.0, 50.0))
    with pytest.raises(ScenarioError, match="mission.goal.*same point"):
        apf_ocp.Scenario(name="s", current=apf_ocp.Uniform(), vehicle=Motorboat(), start=(1.0, 1.0),
                         goal=(1.0, 1.0))


def test_vector_given_as_table_is_a_scenario_error():
    """A pair given as a two-key table ({a = 1, b = 2}) must be reported, not crash."""
    _raises(M, ["mission.start={a = 80, b = 0}"], "mission.start", "pair")


def test_sigma_pair_given_as_table_is_a_scenario_error():
    _raises(M, ["apf.gaussian_sigma={a = 1, b = 2}"], "apf.gaussian_sigma", "pair")


# ------------------------------------------------------------------ property: mutated thesis dicts

THESIS_DICTS = [load_toml(p) for p in THESIS_FILES]
KNOWN_KEYS = sorted(set(TOP_KEYS + STREAM_KEYS + SANDBAR_KEYS + WIND_KEYS + VEHICLE_KEYS + MISSION_KEYS
                        + OBSTACLE_KEYS + APF_KEYS))
WORDS = ["parabolic", "uniform", "shear", "expression", "none", "motorboat", "sailboat", "sailboat_kinematic",
         "heading_boat", "line", "goal", "full", "quadratic", "gaussian", "harmonic", "ellipse",
         "exponential", "inverse_distance", "delta_v", "thesis", "0.5*y*(1 - y)", "x/0", ""]

scalar = st.one_of(
    st.text(max_size=12), st.sampled_from(WORDS),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-300, 300),
    st.integers(), st.integers(-5, 250), st.booleans())
value = st.recursive(
    scalar,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.lists(st.floats(-300, 300) | st.integers(-5, 5), min_size=2, max_size=2),
                            st.dictionaries(st.text(max_size=3), st.floats(-300, 300), min_size=2, max_size=2),
                            st.dictionaries(st.sampled_from(KNOWN_KEYS) | st.text(max_size=6), inner,
                                            max_size=4)),
    max_leaves=8)


def _paths(node, prefix=()):
    """Every (path, is_leaf) in a TOML-shaped tree."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append((prefix + (k,), not isinstance(v, (dict, list))))
        out.extend(_paths(v, prefix + (k,)))
    return out


def _parent(tree, path):
    node = tree
    for part in path[:-1]:
        node = node[part]
    return node


@st.composite
def mutated_thesis_dict(draw):
    data = copy.deepcopy(draw(st.sampled_from(THESIS_DICTS)))
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(data)
        op = draw(st.sampled_from(["replace_leaf", "replace_any", "delete", "add"]))
        if op in ("replace_leaf", "replace_any", "delete") and paths:
            pool = [p for p, leaf in paths if leaf or op != "replace_leaf"] or [p for p, _ in paths]
            path = draw(st.sampled_from(pool))
            parent = _parent(data, path)
            if op == "delete":
                del parent[path[-1]]
                note(f"delete {path}")
            else:
                parent[path[-1]] = new = draw(value)
                note(f"set {path} = {new!r}")
        else:
            tables = [()] + [p for p, _ in paths if isinstance(_get(data, p), dict)]
            where_path = draw(st.sampled_from(tables))
            key, new = draw(st.sampled_from(KNOWN_KEYS) | st.text(max_size=8)), draw(value)
            _get(data, where_path)[key] = new
            note(f"add {where_path + (key,)} = {new!r}")
    return data


def _get(tree, path):
    node = tree
    for part in path:
        node = node[part]
    return node


@settings(max_examples=150, phases=NO_SHRINK)
@given(data=mutated_thesis_dict())
def test_mutated_thesis_dicts_only_raise_scenario_error(data):
    try:
        sc = apf_ocp.scenario_from_dict(data, source="mutant.toml")
    except ScenarioError as err:
        assert str(err).startswith("mutant.toml")
    else:
        assert isinstance(sc, apf_ocp.Scenario)


@settings(max_examples=100, phases=NO_SHRINK)
@given(data=mutated_thesis_dict())
def test_validated_mutants_compile(data):
    """A scenario that passes validation must also compile (or give a ScenarioError)."""
    try:
        sc = apf_ocp.scenario_from_dict(data, source="mutant.toml")
    except ScenarioError:
        return
    try:
        apf_ocp.compile_model(sc)
    except ScenarioError:
        pass


@pytest.mark.parametrize("override", ["stream.width=1e200", "stream.u_max=1e300",
                                      "stream.sandbars=[{xc = 0, yc = 0, sigma_x = 1e200, sigma_y = 1, u_max = 1}]",
                                      "apf.gain=1e308"])
def test_huge_but_finite_numbers_are_rejected_or_compile(override):
    """A huge finite number is either refused when loading (naming its key) or the
    scenario compiles: never an OverflowError."""
    key = override.split("=")[0]
    try:
        sc = apf_ocp.load_scenario(M, [override])
    except ScenarioError as err:
        assert M in str(err) and key in str(err)
        return
    apf_ocp.compile_model(sc)


# ------------------------------------------------------------------ property: random files

def _load_bytes(folder, content: bytes):
    """Write ``content`` to a scenario file in ``folder`` and load it: success or ScenarioError
    naming the file, nothing else."""
    path = folder / "random.toml"
    path.write_bytes(content)
    try:
        apf_ocp.load_scenario(path)
    except ScenarioError as err:
        assert str(path) in str(err)


@settings(max_examples=100)
@given(content=st.binary(max_size=300))
def test_random_bytes_file(tmp_path, content):
    _load_bytes(tmp_path, content)


@settings(max_examples=100)
@given(content=st.text(max_size=300))
def test_random_text_file(tmp_path, content):
    _load_bytes(tmp_path, content.encode("utf-8", "surrogatepass"))


THESIS_LINES = [p.read_text().splitlines() for p in THESIS_FILES]


@settings(max_examples=100)
@given(data=st.data())
def test_mutated_thesis_text_file(tmp_path, data):
    lines = list(data.draw(st.sampled_from(THESIS_LINES)))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(lines) - 1))
        op = data.draw(st.sampled_from(["delete", "duplicate", "edit", "insert"]))
        if op == "delete" and len(lines) > 1:
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "edit" and lines[i]:
            j = data.draw(st.integers(0, len(lines[i]) - 1))
            lines[i] = lines[i][:j] + data.draw(st.text(max_size=4)) + lines[i][j + 1:]
        else:
            key = data.draw(st.sampled_from(KNOWN_KEYS))
            val = data.draw(st.sampled_from(["1", "-1", "0", "nan", "inf", "true", '"x"', "[1, 2]",
                                             "[[1, 0], [0, 1]]", "{a = 1, b = 2}", "1e308", '"full"']))
            lines.insert(i, f"{key} = {val}")
    _load_bytes(tmp_path, "\n".join(lines).encode("utf-8", "surrogatepass"))


@pytest.mark.parametrize("u", ["0.5*y*(1 - y)", "1/0", "10**400", "atan2(y)", "os.system('x')"])
def test_expression_profile_in_a_file(tmp_path, u):
    path = tmp_path / "expr.toml"
    text = MOTORBOAT_TOML.read_text().replace('profile = "parabolic"', 'profile = "expression"')
    text = text.replace("u_max = 5.0", f'u = "{u}"')
    path.write_text(text)
    if u == "0.5*y*(1 - y)":
        sc = apf_ocp.load_scenario(path)
        assert isinstance(sc.current, apf_ocp.ExpressionField) and sc.width == 200.0
    else:
        _raises(path, None, "stream.u")


def test_expression_keys_without_a_profile_say_which_profile_to_set(sailboat_data):
    """u/v given with a width but no profile: the default (parabolic) would ask for u_max;
    the error names the key, the profile it belongs to and the key to set."""
    data = dict(sailboat_data)
    data["stream"] = {"width": 200.0, "u": "0.5", "v": "0"}
    with pytest.raises(apf_ocp.ScenarioError, match=r"stream\.u: belongs to profile 'uniform' or 'expression'.*"
                                                     r"set stream\.profile"):
        apf_ocp.scenario_from_dict(data)
    data["stream"] = {"width": 200.0, "u": "0.5", "v": "0", "profile": "expression"}
    assert apf_ocp.scenario_from_dict(data).current.velocity(1.0, 2.0, 0.0)[0] == 0.5


def test_an_unknown_key_with_control_characters_is_quoted(tmp_path):
    """A key with a newline or an escape code is quoted in the message, never printed raw
    (it could rewrite the user's terminal)."""
    path = tmp_path / "k.toml"
    text = open(M).read() + '\n"bad\\nkey\\u001b[31m" = 1\n'
    path.write_text(text)
    with pytest.raises(apf_ocp.ScenarioError) as err:
        apf_ocp.load_scenario(path)
    message = str(err.value)
    assert "'bad\\nkey\\x1b[31m'" in message and "\x1b" not in message and "\n" not in message
