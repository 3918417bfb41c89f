"""The plant is the truth: thrust limits, solid banks, islands, and the statuses that say
what happened (issue 9).

References are independent of the simulator: fine re-simulation at 0.01 s with the tight
integrator of conftest, closed-form kinematics, and the islands' own geometry.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import apf_ocp
from apf_ocp import Island, ScenarioError
from apf_ocp.model.model import compile_model
from apf_ocp.sim.results import STATUSES
from apf_ocp.sim.simulate import Law, run_law
from apf_ocp.world.vehicles import Motorboat

from conftest import MOTORBOAT_TOML, ROOT, integrate_tight, model_controls

ISLAND_TOML = ROOT / "problems" / "examples" / "island.toml"
FINE_DT = 0.01


def fine_path(scenario, result, dt=FINE_DT):
    """The Result's applied controls re-simulated on the true plant with the tight
    integrator, sampled every ``dt`` seconds: the positions (n, 2)."""
    model = compile_model(scenario)
    U = model_controls(scenario, result)
    t = np.asarray(result.controls["t"], float)
    x = np.array(list(scenario.start) + list(scenario.mission.start_velocity), float)
    out = [x[:2].copy()]
    for k in range(len(U)):
        span = t[k + 1] - t[k]
        n = max(1, int(math.ceil(span / dt - 1e-9)))
        for _ in range(n):
            x = integrate_tight(model, x, U[k], span / n)
            out.append(x[:2].copy())
    return np.array(out)


class Constant(Law):
    """A law that commands the same control every step."""

    def __init__(self, u, hold=0.1):
        self.u, self.hold = np.asarray(u, float), hold

    def __call__(self, t, x):
        return self.u


# ------------------------------------------------------------------ 1. thrust limits

@pytest.fixture(scope="module")
def continuous_u5():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=5"])
    return sc, apf_ocp.solve(sc, "continuous")


def test_continuous_control_never_exceeds_the_thrust_limit(continuous_u5):
    sc, r = continuous_u5
    a = np.hypot(r.controls["accel_x"], r.controls["accel_y"])
    assert sc.vehicle.accel_max == 1.0
    assert np.max(a) <= 1.0 + 1e-9
    # the law asks for far more (Listing B.3's first thrust is ~240 m/s^2): counted and said
    assert r.counters["limited_steps"] > 0
    assert r.counters["max_command_ratio"] > 10.0
    assert any("limited" in w for w in r.warnings)


def test_continuous_status_is_converged_only_when_the_goal_is_met(continuous_u5):
    sc, r = continuous_u5
    met = r.position_error <= sc.mission.goal_tol and r.final_speed <= sc.mission.speed_tol
    assert (r.status == "converged") == met
    if not met:
        assert r.message


def test_the_reported_trajectory_is_the_plants_under_the_applied_controls(continuous_u5):
    sc, r = continuous_u5
    path = fine_path(sc, r)
    np.testing.assert_allclose(path[-1], [r.final_state["x"], r.final_state["y"]], rtol=0, atol=1e-6)


def test_an_idealized_boat_says_so_in_its_scenario():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=5", "vehicle.accel_max=inf"])
    r = apf_ocp.solve(sc, "continuous")
    assert r.counters["limited_steps"] == 0
    assert np.max(np.hypot(r.controls["accel_x"], r.controls["accel_y"])) > 100.0


def test_motorboat_limits_keep_the_direction():
    boat = Motorboat(accel_max=2.0)
    u, ratio = boat.apply_limits([6.0, 8.0], None)
    np.testing.assert_allclose(u, [1.2, 1.6], rtol=1e-15)
    assert ratio == pytest.approx(5.0)
    u, ratio = boat.apply_limits([0.3, 0.4], None)
    np.testing.assert_array_equal(u, [0.3, 0.4])
    assert ratio == pytest.approx(0.25)


def test_a_sail_angle_outside_its_range_is_the_same_sail_half_a_turn_round():
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml")
    model = compile_model(sc)
    x = np.array([80.0, 10.0, 0.5, 0.5])
    theta = math.radians(130.0 + 150.0)  # outside beta +- 90 deg
    u, _ = sc.vehicle.apply_limits([theta, 0.3], sc.wind)
    lo, hi = sc.vehicle.sail_bounds(sc.wind)
    assert lo <= u[0] <= hi
    np.testing.assert_allclose(np.asarray(model.dynamics(x, u, 0.0)).ravel(),
                               np.asarray(model.dynamics(x, [theta, 0.3], 0.0)).ravel(), atol=1e-12)


# ------------------------------------------------------------------ 2. solid banks

def test_a_run_into_the_near_bank_ends_on_it_as_hit_bank():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=0", "mission.start=[80.0, 5.0]"])
    r = run_law("push", compile_model(sc), Constant([0.0, -1.0], hold=0.3), 0.0)
    assert r.status == "hit_bank"
    assert r.trajectory["y"][-1] == 0.0 and min(r.trajectory["y"]) >= 0.0
    # from rest at y = 5 with a = -1: y = 5 - t^2/2 reaches the bank at t = sqrt(10)
    assert r.t_f == pytest.approx(math.sqrt(10.0), abs=1e-9)
    assert "near bank" in r.message and f"t = {math.sqrt(10.0):.3f} s" in r.message
    assert not r.converged


def test_no_point_of_a_run_lies_outside_the_river():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=10", "mission.finish='goal'", "apf.saturate=false",
                                                "vehicle.accel_max=inf"])
    r = apf_ocp.solve(sc, "apf")
    assert r.status in STATUSES
    ys = np.asarray(r.trajectory["y"])
    assert np.all((ys >= 0.0) & (ys <= 200.0))


# ------------------------------------------------------------------ 3. islands

def test_a_collision_between_samples_is_found():
    """A boat at 20 m/s held 0.5 s a step (10 m, 1.25 m between the plant's substeps)
    crosses a 0.4 m island without a sample inside it."""
    isl = Island(center=(80.0, 52.0), radius=0.4)
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=0", "mission.start_velocity=[0.0, 20.0]"])
    sc = sc.replace(islands=(isl,))
    r = run_law("coast", compile_model(sc), Constant([0.0, 0.0], hold=0.5), 0.0)
    assert r.status == "collision"
    # straight at 20 m/s from y = 0: the shore at y = 51.6 is met at t = 2.58 s
    assert r.t_f == pytest.approx(51.6 / 20.0, abs=1e-9)
    assert r.trajectory["y"][-1] == pytest.approx(51.6, abs=1e-9)
    assert "island 0" in r.message


def test_a_start_or_goal_inside_an_island_is_bad_input():
    for key, island in (("mission.start", {"center": [80.0, 1.0], "radius": 5.0}),
                        ("mission.goal", {"center": [120.0, 195.0], "semi_axes": [4.0, 9.0], "angle_deg": 20.0})):
        with pytest.raises(ScenarioError) as info:
            apf_ocp.load_scenario(MOTORBOAT_TOML, {"islands": [island]})
        assert info.value.key == key


@pytest.mark.parametrize("table, key", [
    ({"center": [100.0, 100.0]}, "islands[0]"),
    ({"center": [100.0, 100.0], "radius": 3.0, "semi_axes": [1.0, 2.0]}, "islands[0]"),
    ({"center": [100.0, 100.0], "radius": -3.0}, "islands[0].radius"),
    ({"center": [100.0], "radius": 3.0}, "islands[0].center"),
    ({"center": [100.0, 100.0], "semi_axes": [1.0, 0.0]}, "islands[0].semi_axes[1]"),
    ({"center": [100.0, 100.0], "radius": 3.0, "angel_deg": 3.0}, "islands[0].angel_deg"),
])
def test_bad_island_tables_name_the_key(table, key):
    with pytest.raises(ScenarioError) as info:
        apf_ocp.load_scenario(MOTORBOAT_TOML, {"islands": [table]})
    assert info.value.key == key, str(info.value)


def test_ellipse_level_matches_its_geometry():
    isl = Island(center=(10.0, 20.0), semi_axes=(4.0, 2.0), angle_deg=30.0)
    t = math.radians(30.0)
    along, across = np.array([math.cos(t), math.sin(t)]), np.array([-math.sin(t), math.cos(t)])
    for p, q in ((np.array([10.0, 20.0]) + 4.0 * along, 1.0), (np.array([10.0, 20.0]) + 2.0 * across, 1.0),
                 (np.array([10.0, 20.0]) + 2.0 * along, 0.25)):
        assert isl.level(p) == pytest.approx(q, rel=1e-12)
    assert isl.segment_entry([0.0, 20.0], [20.0, 20.0]) is not None
    assert isl.segment_entry([0.0, 30.0], [20.0, 30.0]) is None


@pytest.fixture(scope="module")
def island_runs():
    sc = apf_ocp.load_scenario(ISLAND_TOML)
    return sc, {m: apf_ocp.solve(sc, m) for m in ("ocp", "hybrid", "apf")}


def _min_level(scenario, path):
    return min(float(np.min(isl.level(path))) for isl in scenario.islands)


def test_the_island_is_on_the_straight_line(island_runs):
    sc, _ = island_runs
    isl = sc.islands[0]
    assert isl.segment_entry(sc.start, sc.goal) is not None


@pytest.mark.parametrize("method", ["ocp", "hybrid"])
def test_ocp_and_hybrid_go_around_the_island_and_reach_B(island_runs, method):
    sc, runs = island_runs
    r = runs[method]
    assert r.status == "converged", r.message
    path = fine_path(sc, r)
    assert _min_level(sc, path) > 1.0, "the re-simulated path enters the island"
    assert np.linalg.norm(path[-1] - np.asarray(sc.goal)) <= sc.mission.goal_tol + 1e-6
    ys = path[:, 1]
    assert np.all((ys >= -1e-6) & (ys <= sc.width + 1e-6))


def test_apf_never_passes_through_the_island(island_runs):
    sc, runs = island_runs
    r = runs["apf"]
    assert r.status in ("converged", "collision", "not_converged")
    path = fine_path(sc, r)
    if r.status == "collision":  # it ends on the shore: nothing of it lies beyond
        assert _min_level(sc, path) >= 1.0 - 1e-3
        assert sc.islands[0].level(path[-1]) == pytest.approx(1.0, abs=1e-3)
    else:
        assert _min_level(sc, path) > 1.0


# ------------------------------------------------------------------ 4. other statuses

def test_a_runaway_boat_is_diverged():
    sc = apf_ocp.load_scenario(MOTORBOAT_TOML, ["stream.u_max=0", "vehicle.accel_max=inf", "mission.max_speed=50",
                                                "mission.finish='goal'", "stream.width=1e6"])
    r = run_law("runaway", compile_model(sc), Constant([100.0, 0.0]), 0.0)
    assert r.status == "diverged"
    assert "max_speed" in r.message
    assert r.final_speed <= 50.0 + 1e-9


def test_ctrl_c_ends_the_run_as_interrupted_with_the_trajectory_so_far():
    class Interrupting(Constant):
        def __call__(self, t, x):
            if t >= 1.0 - 1e-9:
                raise KeyboardInterrupt
            return self.u

    sc = apf_ocp.load_scenario(MOTORBOAT_TOML)
    r = run_law("stop", compile_model(sc), Interrupting([0.0, 0.5]), 0.0)
    assert r.status == "interrupted"
    assert r.t_f == pytest.approx(1.0, abs=1e-9) and len(r.trajectory["t"]) == 11
    assert "interrupted at t = 1 s" in r.message


def test_every_sail_fallback_is_a_warning():
    r = apf_ocp.solve(ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml", "apf")
    assert r.counters["sail_fallback"] == r.counters["steps"]
    assert any("every sail solve fell back" in w for w in r.warnings)
    again = apf_ocp.Result.from_json(r.to_json())
    assert again.warnings == r.warnings


def test_statuses_are_the_documented_ones():
    assert STATUSES == ("converged", "not_converged", "infeasible", "hit_bank", "collision", "diverged",
                        "interrupted", "left_grid")
    text = (ROOT / "docs" / "api.md").read_text()
    for status in STATUSES:
        assert f"`{status}`" in text, status


def test_ctrl_c_from_outside_saves_the_partial_run_and_exits_130(tmp_path):
    """A real SIGINT to `apf-ocp solve`: exit 130, the run so far in --json as interrupted."""
    import json
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "partial.json"
    proc = subprocess.Popen([sys.executable, "-m", "apf_ocp", "solve", str(MOTORBOAT_TOML), "--method", "apf",
                             "--set", "stream.u_max=0", "--set", "mission.t_max=2500", "--set", "apf.dt=0.01",
                             "--json", str(out), "--quiet"], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)  # imports and the first steps; the run itself takes far longer
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted at t = " in err
    d = json.loads(out.read_text())
    assert d["status"] == "interrupted" and 0 < d["t_f"] < 2500
    assert len(d["trajectory"]["t"]) == len(d["controls"]["t"])


@pytest.mark.parametrize("u, method, where", [("log(x-1000)", "apf", "(70, 0)"), ("1/(x-80)", "ocp", "(80, 25)")])
def test_a_current_that_is_not_finite_where_the_run_goes_is_bad_input(tmp_path, u, method, where):
    from apf_ocp.cli.commands import main
    path = tmp_path / "nonfinite.toml"
    path.write_text(f'''name = "nonfinite"
[stream]
profile = "expression"
u = "{u}"
[vehicle]
type = "motorboat"
accel_max = 1.0
[mission]
start = [70.0, 0.0]
goal = [90.0, 50.0]
''')
    with pytest.raises(ScenarioError) as info:
        apf_ocp.solve(path, method)
    assert info.value.key == "stream.u" and where in info.value.problem
    assert main(["solve", str(path), "--method", method, "--quiet", "--json", str(tmp_path / "r.json")]) == 2
    assert not (tmp_path / "r.json").exists()


def test_a_hybrid_whose_apf_fallback_cannot_finish_is_bad_input():
    """Found by the fuzzed files: apf.dt = 1e-8 made one fallback 5e7 APF steps long."""
    with pytest.raises(ScenarioError) as info:
        apf_ocp.solve(apf_ocp.load_scenario(MOTORBOAT_TOML, ["apf.dt=1e-8"]), "hybrid")
    assert info.value.key == "apf.dt" and "at most" in info.value.problem


@pytest.mark.parametrize("overrides, key, method", [
    ({"islands": [{"center": [50.0, 80.0], "radius": 1e-160}]}, "islands[0].radius", "ocp"),
    ({"islands": [{"center": [50.0, 80.0], "semi_axes": [1e-300, 1.0]}]}, "islands[0].semi_axes[0]", "hybrid"),
    ({"hybrid.dt": 5e-324}, "hybrid.horizon", "apf"),
    ({"ocp.t_f_max": 0.0005}, "ocp.t_f_max", "ocp"),
    ({"vehicle.type": "heading_boat", "vehicle.speed": 5.0, "vehicle.accel_max": None, "ocp.discretization": "thesis"},
     "ocp.discretization", "ocp"),
])
def test_fuzzed_crashes_are_bad_input(overrides, key, method):
    """Minimised cases the fuzzed files found: each crashed with an exception; now exit 2."""
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if "vehicle.type" in overrides:
        from apf_ocp.scenario.scenario_file import apply_overrides, read_toml, scenario_from_dict
        data = read_toml(MOTORBOAT_TOML)
        data["vehicle"] = {"type": "heading_boat", "speed": 5.0}
        data.pop("continuous", None)
        data = apply_overrides(data, {"ocp.discretization": "thesis"})
        with pytest.raises(ScenarioError) as info:
            apf_ocp.solve(scenario_from_dict(data, str(MOTORBOAT_TOML)), method)
    else:
        with pytest.raises(ScenarioError) as info:
            apf_ocp.solve(apf_ocp.load_scenario(MOTORBOAT_TOML, overrides), method)
    assert info.value.key == key, str(info.value)


def test_a_vanishing_wind_gives_a_finite_time_guess():
    from apf_ocp.world.fields import Wind
    from apf_ocp.world.vehicles import KinematicSailboat
    t = KinematicSailboat().time_guess(100.0, Wind(5e-324, 60.0))
    assert math.isfinite(t) and t > 0
