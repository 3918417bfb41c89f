"""The OCP's truth around islands and at the goal (issue 22): one arrival rule, contact judged
on the re-simulated path, no tunnelling between nodes, blocked waters infeasible, and a
default search that finds the best way round the islands.

References are independent of the package's integrators: scipy's ``solve_ivp`` (DOP853 at
rtol = atol = 1e-11) on the motorboat's equations and the current written here in NumPy,
under the Result's piecewise-constant controls.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings as hyp_settings, strategies as st
from scipy.integrate import solve_ivp

import apf_ocp
from apf_ocp import Island, ScenarioError
from apf_ocp.guidance.apf_rollout import apf_guess
from apf_ocp.ocp.initial_guess import detour_guesses, guesses
from apf_ocp.world.islands import blocked
from apf_ocp.ocp import build_ocp, solve_problem

from conftest import ROOT

STRAIT = ROOT / "problems" / "examples" / "tidal_strait.toml"


def strait_current(x, y, t):
    """The tidal strait's current [m/s], as its scenario file writes it."""
    return 1.2 * math.sin(2 * math.pi * (t + 300.0) / 1200.0) * y * (400.0 - y) / 40000.0, 0.0


def resimulate(scenario, result, current, samples=60):
    """(positions (n, 2), final state, final ground velocity): the motorboat's equations
    r' = v + c(r, t), v' = a, integrated by solve_ivp under the Result's controls."""
    a = np.column_stack([result.controls["accel_x"], result.controls["accel_y"]])
    t = np.asarray(result.controls["t"], float)
    s = np.array(list(scenario.start) + list(scenario.mission.start_velocity), float)
    out = [s[:2]]
    for k in range(len(a)):
        def rhs(tt, z, k=k):
            cx, cy = current(z[0], z[1], tt)
            return [z[2] + cx, z[3] + cy, a[k, 0], a[k, 1]]
        sol = solve_ivp(rhs, (t[k], t[k + 1]), s, method="DOP853", rtol=1e-11, atol=1e-11, dense_output=True)
        out.extend(sol.sol(np.linspace(t[k], t[k + 1], samples + 1)[1:])[:2].T)
        s = sol.y[:, -1]
    cx, cy = current(s[0], s[1], t[-1])
    return np.array(out), s, np.array([s[2] + cx, s[3] + cy])


def clearance(island, path) -> float:
    """The smallest distance [m] from the path to the island's shore (exact for a circle; for
    an ellipse the level function's lower bound)."""
    return float(np.min(island.clearance(path)))


# ------------------------------------------------------------------ 1. one arrival rule

def test_a_motorboat_stops_over_the_ground_where_a_current_flows():
    """A goal mid-river where the current is 0.7 m/s: the OCP's terminal velocity is over the
    ground (its velocity through the water is minus the current), and both the OCP and the
    hybrid converge at a ground speed within speed_tol, checked by re-simulation."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               {"stream.u_max": 0.7, "mission.goal": [120.0, 100.0], "mission.finish": "goal"})
    ocp = apf_ocp.solve(sc, "ocp")
    assert ocp.status == "converged"
    def current(x, y, t):
        return 4 * 0.7 * y * (200.0 - y) / 200.0 ** 2, 0.0
    _, end, ground = resimulate(sc, ocp, current)
    assert np.hypot(*(end[:2] - np.asarray(sc.goal))) <= 1e-3
    assert np.hypot(*ground) <= 1e-3  # at rest over the ground
    assert end[2] == pytest.approx(-0.7, abs=1e-3)  # so moving upstream through the water
    hybrid = apf_ocp.solve(sc, "hybrid")
    assert hybrid.status == "converged"
    assert hybrid.final_speed <= sc.mission.speed_tol


def test_an_ocp_whose_plan_misses_on_the_plant_is_not_converged():
    """The propagated OCP (planning without the current) is judged on the plant like any
    closed loop: it misses the goal and says by how much."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               {"stream.u_max": 0.7, "mission.goal": [120.0, 100.0], "mission.finish": "goal",
                                "ocp.knows_current": False})
    r = apf_ocp.solve(sc, "ocp")
    assert r.status == "not_converged"
    assert r.position_error > sc.mission.goal_tol
    assert "goal_tol" in r.message


def test_the_goal_end_rule_takes_the_goal_velocity_over_the_ground():
    """A closed loop whose goal velocity is 1 m/s along x ends at the goal only once its
    ground velocity is within speed_tol of it, and is then converged."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               {"stream.u_max": 0.0, "mission.goal": [120.0, 100.0], "mission.finish": "goal",
                                "mission.goal_velocity": [1.0, 0.0], "mission.speed_tol": 0.3})
    r = apf_ocp.solve(sc, "ocp")
    assert r.status == "converged"
    v = np.array([r.trajectory["vx"][-1], r.trajectory["vy"][-1]])
    assert np.hypot(*(v - [1.0, 0.0])) <= 1e-6 and r.final_speed <= 1e-6


# ------------------------------------------------------------------ 2. islands

@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3),
       st.floats(0.2, 2.0), st.floats(0.2, 2.0), st.floats(-90, 90))
@hyp_settings(max_examples=300, deadline=None)
def test_the_chord_condition_keeps_a_chord_out_of_the_island(x0, y0, x1, y1, a, b, angle):
    """Both ends of a chord at level q >= 1 + |A (p1 - p0)|^2 / 4 (the NLP's island constraint
    between samples, margin 0): no point of the chord is inside the ellipse."""
    isl = Island(center=(0.0, 0.0), semi_axes=(a, b), angle_deg=angle)
    p0, p1 = np.array([x0, y0]), np.array([x1, y1])
    A = isl.matrix
    quarter = 0.25 * float(np.sum((A @ (p1 - p0)) ** 2))
    if isl.level(p0) >= 1.0 + quarter and isl.level(p1) >= 1.0 + quarter:
        s = np.linspace(0.0, 1.0, 2001)[:, None]
        assert np.min(isl.level(p0 + s * (p1 - p0))) >= 1.0 - 1e-12
        assert isl.segment_entry(p0, p1) is None


@pytest.fixture(scope="module")
def strait():
    sc = apf_ocp.load_scenario(STRAIT)
    return sc, apf_ocp.solve(sc, "ocp")


def test_the_strait_ocp_clears_both_islands_on_an_independent_resimulation(strait):
    sc, r = strait
    assert r.status == "converged", r.message
    path, end, ground = resimulate(sc, r, strait_current)
    for island in sc.islands:
        assert clearance(island, path) > 0.0
    assert np.hypot(*(end[:2] - np.asarray(sc.goal))) <= 1e-3 and np.hypot(*ground) <= 1e-3
    # the islands are on the straight line: the plan had to choose a side of each
    for island in sc.islands:
        assert island.segment_entry(np.asarray(sc.start), np.asarray(sc.goal)) is not None


def test_the_default_search_finds_the_best_way_round(strait):
    """Every seed solved on the full grid (each way round the islands, the APF rollout, the
    straight lines): the default search is within 1% of the best of them, and the
    straight line alone is not (so the seeds matter)."""
    sc, r = strait
    problem = build_ocp(sc)
    p = problem.parameters()
    found = {}
    for label, w0 in detour_guesses(problem) + [("APF", apf_guess(problem))] + guesses(problem, 1):
        sol = problem.nlp.solve(p, w0)
        if sol.success:
            found[label] = sol.t_f
    assert len(detour_guesses(problem)) == 4
    best = min(found.values())
    assert r.t_f <= 1.01 * best
    line = [v for k, v in found.items() if k.startswith("line")]
    assert line and line[0] > 1.05 * best


def test_a_small_rock_is_not_tunnelled_at_the_default_nodes():
    """A 4 m rock on the straight line of a 200 m crossing (30 intervals of about 7 m): the
    plan's re-simulated path goes round it, by at least half the margin."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               {"stream.u_max": 1.0, "mission.start": [100.0, 0.0], "mission.goal": [100.0, 200.0],
                                "mission.finish": "goal", "islands": [{"center": [100.0, 100.0], "radius": 2.0}]})
    r = apf_ocp.solve(sc, "ocp")
    assert r.status == "converged", r.message
    def current(x, y, t):
        return 4 * 1.0 * y * (200.0 - y) / 200.0 ** 2, 0.0
    path, end, _ = resimulate(sc, r, current)
    assert clearance(sc.islands[0], path) >= 0.5 * sc.mission.island_margin
    assert np.hypot(*(end[:2] - np.asarray(sc.goal))) <= 1e-3


def test_a_strait_closed_by_an_island_is_infeasible_and_says_why():
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               {"stream.u_max": 0.3, "mission.start": [0.0, 100.0], "mission.goal": [300.0, 100.0],
                                "mission.finish": "goal", "islands": [{"center": [150.0, 100.0], "radius": 110.0}]})
    assert blocked(sc, sc.mission.island_margin)
    r = apf_ocp.solve(sc, "ocp")
    assert r.status == "infeasible"
    assert "no path joins the start to the goal" in r.message and "mission.island_margin" in r.message


def test_blocked_sees_a_gap_and_its_margin():
    """A gap of 2 m between an island and the bank is water; grown by a 2.5 m margin it is not."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               {"mission.start": [0.0, 100.0], "mission.goal": [300.0, 100.0],
                                "mission.finish": "goal", "islands": [{"center": [150.0, 99.0], "radius": 99.0}]})
    assert blocked(sc, 0.25) is None
    assert blocked(sc, 2.5) is not None


@pytest.mark.parametrize("key, point", [("mission.start", [100.0, 0.0]), ("mission.goal", [100.0, 200.0])])
def test_a_start_or_goal_within_the_margin_is_bad_input_naming_it(key, point):
    """0.1 m from an island's shore, inside the 0.25 m the OCP keeps: bad input that names
    the point's key and mission.island_margin."""
    centre = [point[0], point[1] + (5.1 if point[1] == 0.0 else -5.1)]
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               {"mission.start": [100.0, 0.0], "mission.goal": [100.0, 200.0],
                                "islands": [{"center": centre, "radius": 5.0}]})
    with pytest.raises(ScenarioError) as err:
        apf_ocp.solve(sc, "ocp")
    assert err.value.key == key and "mission.island_margin" in str(err.value)
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               {"mission.start": [100.0, 0.0], "mission.goal": [100.0, 200.0],
                                "mission.island_margin": 0.05, "islands": [{"center": centre, "radius": 5.0}]})
    assert apf_ocp.solve(sc, "ocp").status in ("converged", "not_converged")


def test_the_search_keeps_the_seed_of_its_optimum(strait):
    """The default search's optimum records the full-grid seed it came from; solved again
    from that seed, the NLP reaches the same optimum (the generated C starts from it)."""
    sc, r = strait
    problem = build_ocp(sc)
    best, _ = solve_problem(problem)
    again = problem.nlp.solve(problem.parameters(), best.extra["w0"])
    assert again.success and again.t_f == pytest.approx(best.t_f, rel=1e-6)
    assert best.t_f == pytest.approx(r.t_f, rel=1e-6)


@pytest.mark.skipif(__import__("shutil").which("cc") is None, reason="no C compiler")
def test_the_generated_c_ocp_reaches_the_default_searchs_optimum(strait, tmp_path):
    """The export bakes in the seed of Python's best optimum: the C OCP solved from it (fatrop,
    the MX transcription) reaches the same t_f, and its plan replayed on the C plant arrives."""
    from apf_ocp import codegen
    sc, r = strait
    manifest = codegen.generate(sc, "ocp", tmp_path / "strait")
    codegen.build(manifest)
    c = codegen.run_harness(manifest)
    assert c["plan"]["ok"] is True
    assert c["plan"]["t_f"] == pytest.approx(r.t_f, rel=1e-5)
    assert c["replay"]["ended"] == "goal"


def test_contact_is_judged_on_the_resimulated_path_not_on_chords_between_nodes():
    """A converged plan judged again with a small island added where it bulges: on the chord
    between two nodes, off the curved path (the chord test would call it a collision), it is
    no contact; on the path itself, it is a collision named on the re-simulated run."""
    from apf_ocp.ocp.run import ocp_result
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml", {"stream.u_max": 2.0, "ocp.nodes": 8})
    problem = build_ocp(sc)
    best, sols = solve_problem(problem)
    def current(x, y, t):
        return 4 * 2.0 * y * (200.0 - y) / 200.0 ** 2, 0.0
    ref = apf_ocp.solve(sc, "ocp")
    path, _, _ = resimulate(sc, ref, current, samples=600)
    nodes = best.states[:, :2]
    def sag_of(k):  # (the chord's middle, the path's nearest point to it, their distance less a sample)
        mid = 0.5 * (nodes[k] + nodes[k + 1])
        leg = path[600 * k:600 * (k + 1) + 1]  # the path over interval k, about 2 cm between samples
        gaps = np.hypot(*(leg - mid).T)
        return mid, leg[int(np.argmin(gaps))], float(np.min(gaps)) - 0.03
    chord_mid, path_mid, sag = max((sag_of(k) for k in range(len(nodes) - 1)), key=lambda m: m[2])
    assert sag > 0.05  # the path bulges off the chord
    on_chord = sc.replace(islands=(Island(center=tuple(chord_mid), radius=sag / 3),))
    r = ocp_result(build_ocp(on_chord), best, sols)
    assert r.status == "converged", r.message
    on_path = sc.replace(islands=(Island(center=tuple(path_mid), radius=sag / 3),))
    r = ocp_result(build_ocp(on_path), best, sols)
    assert r.status == "collision" and "re-simulated" in r.message


def test_the_cli_refuses_a_start_within_the_margin_with_exit_2(tmp_path):
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-m", "apf_ocp", "solve", str(ROOT / "problems" / "thesis" / "motorboat.toml"),
                           "--method", "ocp", "--set", "islands=[{center=[80.0,5.1],radius=5.0}]",
                           "--json", str(tmp_path / "r.json")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "mission.start" in proc.stderr and "mission.island_margin" in proc.stderr
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("path, overrides", [
    (ROOT / "problems" / "examples" / "eddy_heading_boat.toml", {"islands": [{"center": [15.0, 50.0], "radius": 5.0}]}),
    (ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml",
     {"vehicle": {"type": "sailboat_kinematic"}, "islands": [{"center": [100.0, 100.0], "radius": 10.0}]}),
])
def test_vehicles_without_a_velocity_state_plan_round_islands(path, overrides):
    """The island search on the relaxed problem of a 2-state vehicle: its detour seeds carry
    relaxed controls (a velocity through the water), there is no APF seed, and the default
    is no worse than the best of the search's own refined optima, clear of the island."""
    sc = apf_ocp.load_scenario(path, overrides)
    problem = build_ocp(sc)
    relaxed = __import__("apf_ocp.ocp.problem", fromlist=["relaxed_problem"]).relaxed_problem(problem)
    for _, w0 in detour_guesses(relaxed):
        u = relaxed.nlp.unpack(w0)[1]
        assert u.shape[1] == relaxed.nlp.nu and not np.allclose(u[:, 0], u[:, 1])
    r = apf_ocp.solve(sc, "ocp")
    assert r.status == "converged", r.message
    assert not any("APF" in s["guess"] for s in r.extra["starts"])
    refined = [s["t_f"] for s in r.extra["starts"] if s["guess"].startswith("refined") and s["success"]]
    assert refined and r.t_f <= min(refined) + 1e-9
    path_xy = np.column_stack([r.trajectory["x"], r.trajectory["y"]])
    assert np.min(sc.islands[0].clearance(path_xy)) > 0.0


def test_a_point_within_bank_tol_past_a_bank_is_put_on_it_and_one_beyond_is_not():
    from apf_ocp.sim.contact import BANK_TOL, onto_banks
    states = np.array([[0.0, -0.5 * BANK_TOL, 1.0], [1.0, 10.0 + 0.5 * BANK_TOL, 2.0],
                       [2.0, -2 * BANK_TOL, 3.0], [3.0, 10.0 + 2 * BANK_TOL, 4.0], [4.0, 5.0, 5.0]])
    out = onto_banks(states, 10.0)
    assert out[:, 1].tolist() == [0.0, 10.0, -2 * BANK_TOL, 10.0 + 2 * BANK_TOL, 5.0]
    assert np.array_equal(out[:, [0, 2]], states[:, [0, 2]])  # only y moves
    assert states[0, 1] < 0.0  # a copy: the input is untouched
    assert np.array_equal(onto_banks(states, None), states)  # no banks (an open sea)
