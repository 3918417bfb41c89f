"""The time-to-go field (issue 13, in progress): Zermelo's HJB solution on a grid
against closed-form and quadrature references and against the minimum-time OCP, its
first-order convergence, its interpolant and its characteristic path."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import apf_ocp
from apf_ocp.errors import ScenarioError
from apf_ocp.zermelo.field import cached_time_to_go, time_to_go
from apf_ocp.world.vehicles import HeadingBoat, Motorboat

from test_zermelo import PROFILES, reference, uniform_reference

ROOT = Path(__file__).resolve().parents[1]
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"


def boat(current, start, goal, speed=1.0, width=None, **mission):
    return apf_ocp.Scenario(name="ttg", current=current, vehicle=HeadingBoat(speed=speed), start=start, goal=goal,
                            width=width, mission=apf_ocp.Mission(finish="goal", **mission))


def table_3_1_boat(start=(80.0, 0.0)):
    """The Table 3.1 stream (Eq. 3.1-3.4) with a heading boat at 15 m/s (faster than the
    12.5 m/s peak current, so every point reaches the goal)."""
    sc = apf_ocp.load_scenario(SAILBOAT, ["mission.finish='goal'", "ocp.nodes=60"])
    return sc.replace(vehicle=HeadingBoat(speed=15.0), wind=None, start=start)


def test_uniform_current_matches_the_closed_form():
    """In a uniform current T is the goal's cone, which the solver factors out exactly: what is
    left is the heading discretization and the spline (the first-order solver was 0.033 s off at
    0.25 m; tests/test_hjb_order.py checks the order on a shear)."""
    c, goal = (0.3, 0.1), (10.0, 10.0)
    sc = boat(apf_ocp.Uniform(*c), (0.0, 0.0), goal)
    starts = [(0.0, 0.0), (-3.0, 6.0), (14.0, 2.0), (5.0, 14.0), (8.0, -4.0)]
    for h in (0.5, 0.25):
        ttg = time_to_go(sc, resolution=h)
        error = max(abs(ttg(*s) - uniform_reference(np.array(c), np.subtract(goal, s))[0]) for s in starts)
        assert error <= 2e-3, (h, error)  # measured 2-3e-4 s on an 11 s crossing


@pytest.mark.parametrize("profile", ["shear", "parabolic"])
def test_a_current_along_x_matches_the_quadrature_reference(profile):
    ref = reference(profile, 6.0)
    sc = boat(PROFILES[profile][2](), (0.0, 0.0), (6.0, 10.0), width=10.0)
    err = {h: abs(time_to_go(sc, resolution=h)(0.0, 0.0) - ref.T) for h in (0.2, 0.1)}
    assert err[0.1] <= 0.03 and err[0.1] <= 0.7 * err[0.2]  # shear: 0.041 then 0.024 s of 10.5 s


def test_table_3_1_converges_to_the_ocp_at_first_order():
    sc = table_3_1_boat()
    ocp = apf_ocp.solve(sc.replace(ocp=apf_ocp.OCPSettings(nodes=200)), "ocp")
    assert ocp.status == "converged"
    err = {h: abs(time_to_go(sc, resolution=h)(*sc.start) - ocp.t_f) for h in (4.0, 2.0)}
    assert err[2.0] <= 0.5 * err[4.0] and err[2.0] < 0.03  # measured 0.051 and 0.021 s of 14.01 s


def test_twenty_random_starts_agree_with_the_ocp_within_the_grid_error():
    sc = table_3_1_boat()
    coarse, fine = time_to_go(sc, resolution=2.0), time_to_go(sc, resolution=1.0)
    rng = np.random.default_rng(13)
    worst = {2.0: 0.0, 1.0: 0.0}
    for _ in range(20):
        s = (rng.uniform(20.0, 200.0), rng.uniform(0.0, 150.0))
        r = apf_ocp.solve(sc.replace(start=s), "ocp")
        assert r.status == "converged"
        worst[2.0] = max(worst[2.0], abs(coarse(*s) - r.t_f))
        worst[1.0] = max(worst[1.0], abs(fine(*s) - r.t_f))
    assert worst[1.0] <= 0.6 * worst[2.0]  # first order: the worst error halves with the spacing
    assert worst[1.0] <= 0.05              # measured 0.039 s (of 5-18 s) at 1 m


def test_the_characteristic_path_is_a_feasible_near_optimal_crossing():
    sc = table_3_1_boat()
    ttg = time_to_go(sc, resolution=2.0)
    t, path = ttg.characteristic_path(sc.start)
    np.testing.assert_allclose(path[-1], sc.goal)
    assert np.all((path[:, 1] >= -1e-6) & (path[:, 1] <= 200.0 + 1e-6))
    ocp = apf_ocp.solve(sc, "ocp")
    assert ocp.t_f - 1e-3 <= t[-1] <= 1.002 * ocp.t_f  # a real path: not faster than the optimum


def test_the_characteristic_path_goes_round_an_island_in_about_t_of_a():
    """problems/examples/island.toml: an island on the straight line from A to B.  The
    path follows the field's descent round it to the goal (issue 22: it once stuck by the
    shore, ran 10 T(A) and then went straight through the island)."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "island.toml")
    ttg = time_to_go(sc, resolution=2.0)
    t, path = ttg.characteristic_path(sc.start)
    np.testing.assert_allclose(path[-1], sc.goal)
    assert np.all(np.diff(t) > 0)
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))]
    s = np.linspace(0.0, arc[-1], int(arc[-1] / 0.02) + 1)  # every 2 cm along the path
    dense = np.column_stack([np.interp(s, arc, path[:, 0]), np.interp(s, arc, path[:, 1])])
    assert sc.islands[0].level(dense).min() > 1.0
    T_A = ttg(*sc.start)
    assert abs(t[-1] - T_A) <= 0.03 * T_A  # measured 28.40 s against T(A) = 28.33 s (28.38 / 28.34 at 1.2 m)


def test_the_interpolant_goes_through_the_grid_values_with_a_gradient():
    ttg = time_to_go(boat(apf_ocp.Uniform(0.3, 0.1), (0.0, 0.0), (10.0, 10.0)), resolution=1.0)
    j, i = 7, 9
    assert ttg(ttg.x[i], ttg.y[j]) == pytest.approx(ttg.values[j, i], abs=1e-9)
    import casadi as ca
    r = ca.SX.sym("r", 2)
    grad = ca.Function("g", [r], [ca.gradient(ttg.at()(r), r)])
    p, e = np.array([2.3, 4.1]), 1e-6
    fd = [(ttg(*(p + e * d)) - ttg(*(p - e * d))) / (2 * e) for d in np.eye(2)]
    np.testing.assert_allclose(np.asarray(grad(p)).ravel(), fd, rtol=1e-6)
    # along -grad T the boat's speed over ground makes dT/dt = -1 (the HJB equation, to the grid's error)
    g = np.asarray(grad(p)).ravel()
    a = -g / np.linalg.norm(g)
    assert g @ (np.array([0.3, 0.1]) + a) == pytest.approx(-1.0, abs=0.02)


def test_bad_input():
    with pytest.raises(ScenarioError, match="covers the heading boat, the motorboat") as err:
        from apf_ocp.world.vehicles import KinematicSailboat
        time_to_go(apf_ocp.load_scenario(SAILBOAT).replace(vehicle=KinematicSailboat()))
    assert err.value.key == "vehicle.type"
    sc = boat(apf_ocp.Uniform(0.3, 0.1), (0.0, 0.0), (10.0, 10.0))
    with pytest.raises(ScenarioError, match="outside the bounds"):
        time_to_go(sc, bounds=(0.0, 5.0, 0.0, 5.0))
    with pytest.raises(ScenarioError, match="resolution"):
        time_to_go(sc, resolution=-1.0)
    with pytest.raises(ScenarioError, match="steady current"):  # the steady readers (the APF's potential)
        cached_time_to_go(boat(apf_ocp.ExpressionField("0.1*sin(t)", "0"), (0.0, 0.0), (10.0, 10.0)))


def test_the_local_minimum_example_converges_on_the_time_to_go_potential_without_escape():
    path = ROOT / "problems" / "examples" / "local_minimum.toml"
    trapped = apf_ocp.solve(apf_ocp.load_scenario(path), "apf")
    assert trapped.status == "not_converged"  # the quadratic potential's local minimum, no escape
    sc = apf_ocp.load_scenario(path, ["apf.attractive='time_to_go'"])
    assert not sc.apf.escape
    r = apf_ocp.solve(sc, "apf")
    assert r.status == "converged" and r.counters["stalls"] == 0 and r.counters["escape_steps"] == 0
    assert max(abs(x) for x in r.trajectory["x"]) > 5.0  # around the obstacle, not through it


def test_in_still_water_the_time_to_go_potential_is_the_quadratic_one():
    """V T is the distance when nothing flows, so 1/2 q (V T)^2 = 1/2 q d^2."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "local_minimum.toml",
                               ["apf.attractive='time_to_go'"]).replace(obstacles=())
    m = apf_ocp.compile_model(sc)
    for p in ((0.0, 0.0), (30.0, 60.0), (-40.0, 120.0)):
        d2 = (p[0] - sc.goal[0]) ** 2 + (p[1] - sc.goal[1]) ** 2
        assert float(m.phi(p)) == pytest.approx(0.5 * 0.01 * d2, rel=0.01)


def test_the_sailboats_speed_is_its_best_acceleration_along_the_heading():
    """V(heading) = sqrt(a d) / 2 with a the push circle's extent along the heading plus the
    drag's along -y: R (1 + cos(th - beta)) + D max(0, -sin th) (Eq. 3.7, A.1)."""
    from apf_ocp.zermelo.field import sustained_speed
    sc = apf_ocp.load_scenario(SAILBOAT)
    V, speed = sustained_speed(sc)
    d = math.hypot(40.0, 200.0)
    beta = math.radians(130.0)
    for th in (beta, beta + math.pi, -math.pi / 2, 0.3):
        a = 5.0 * (1 + math.cos(th - beta)) + 2.0 * max(0.0, -math.sin(th))
        assert float(speed(th)) == pytest.approx(0.5 * math.sqrt(a * d), rel=1e-12)
    assert V == pytest.approx(float(speed(math.atan2(200.0, 40.0))))


def test_the_motorboats_sustained_speed_reduction_against_the_ocp():
    """The motorboat has no speed bound; the field assumes the mean speed of a bang-bang
    crossing, sqrt(a d) / 2.  Measured T(A) / OCP t_f: 1.001, 0.990, 1.024 at U_max = 0, 2, 5."""
    for u_max in (0, 2, 5):
        sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml", [f"stream.u_max={u_max}"])
        ratio = time_to_go(sc, resolution=2.0)(*sc.start) / apf_ocp.solve(sc, "ocp").t_f
        assert 0.97 <= ratio <= 1.04, (u_max, ratio)


def test_the_ocp_seeded_from_the_characteristic_path_needs_one_solve():
    sc = table_3_1_boat()
    default = apf_ocp.solve(sc.replace(ocp=apf_ocp.OCPSettings(nodes=30)), "ocp")
    seeded = apf_ocp.solve(sc.replace(ocp=apf_ocp.OCPSettings(nodes=30, initial_guess="time_to_go")), "ocp")
    assert seeded.status == "converged"
    assert len(seeded.extra["starts"]) == 1 and "characteristic" in seeded.extra["starts"][0]["guess"]
    assert seeded.t_f == pytest.approx(default.t_f, rel=1e-9)
    assert seeded.extra["starts"][0]["iterations"] <= 10  # measured 6 (the default search: 36 in three solves)


def test_the_sailboat_ocp_seeded_from_the_characteristic_reaches_the_table_3_1_optimum():
    """ocp.initial_guess = "time_to_go" on the Table 3.1 sailboat at N = 30: the path seeds one
    relaxed solve, whose optimum seeds the original: the best-known 17.0164 s.  (The same
    path seeding the original directly ends in local optima of 17.20-17.46 s.)"""
    sc = apf_ocp.load_scenario(SAILBOAT, ["ocp.nodes=30", "ocp.initial_guess='time_to_go'"])
    r = apf_ocp.solve(sc, "ocp")
    assert r.status == "converged"
    assert r.t_f == pytest.approx(17.0164, abs=5e-5)
    starts = r.extra["starts"]
    assert len(starts) == 2 and "characteristic" in starts[0]["guess"] and starts[0]["guess"].startswith("relaxed")
    motor = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml", ["ocp.initial_guess='time_to_go'"])
    seeded, default = apf_ocp.solve(motor, "ocp"), apf_ocp.solve(motor.replace(ocp=apf_ocp.OCPSettings()), "ocp")
    assert len(seeded.extra["starts"]) == 1 and seeded.t_f == pytest.approx(default.t_f, rel=1e-7)


@pytest.mark.parametrize("u_max", [0, 10])
def test_the_hybrid_on_the_time_to_go_terminal_is_within_5_percent_of_the_ocp(u_max):
    """hybrid.terminal = "time_to_go" on the Table 3.4 motorboat: the goal captured (finish
    line, x within 1 m, at most 0.5 m/s) within 1.05 x the OCP's t_f, where the APF
    terminal takes 1.06-1.12 x.  Measured t_f/OCP 1.015 and 1.029 (docs/time_to_go.md)."""
    path = ROOT / "problems" / "thesis" / "motorboat.toml"
    sc = apf_ocp.load_scenario(path, [f"stream.u_max={u_max}", "hybrid.terminal='time_to_go'"])
    ocp = apf_ocp.solve(sc, "ocp")
    r = apf_ocp.solve(sc, "hybrid")
    assert ocp.status == "converged" and r.status == "converged"
    assert r.x_distance_from_goal <= 1.0 and r.final_speed <= 0.5
    assert r.t_f <= 1.05 * ocp.t_f, (r.t_f, ocp.t_f)
    apf = apf_ocp.solve(sc.replace(hybrid=dataclasses.replace(sc.hybrid, terminal="apf")), "hybrid")
    assert r.t_f < apf.t_f


def test_the_terminal_time_is_the_bang_bang_time_of_the_double_integrator():
    """t = (2 sqrt(a d + s^2/2) - s)/a: accelerating to v_peak = sqrt(a d + s^2/2), then
    braking to rest, covers exactly d (checked by integrating the two arcs)."""
    from apf_ocp.guidance.terminal import double_integrator_time
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, d = rng.uniform(0.2, 3.0), rng.uniform(0.5, 300.0)
        s = rng.uniform(-1.0, 1.0) * math.sqrt(2 * a * d)
        t = float(double_integrator_time(d, s, a))
        peak = math.sqrt(a * d + s * s / 2)
        t_up, t_down = (peak - s) / a, peak / a
        assert t == pytest.approx(t_up + t_down, rel=1e-9)
        covered = s * t_up + a * t_up ** 2 / 2 + peak * t_down - a * t_down ** 2 / 2
        assert covered == pytest.approx(d, rel=1e-6)
    assert float(double_integrator_time(100.0, 0.0, 1.0)) == pytest.approx(20.0, rel=1e-9)  # 2 sqrt(d/a)


def test_the_asymmetric_terminal_time_covers_the_distance_and_is_the_fastest_bang_bang():
    """Accelerating at a+ to v_peak, then braking at a- to rest, covers exactly d (the two
    arcs integrated), and no other switching speed of the same bang-bang does it faster."""
    from apf_ocp.guidance.terminal import double_integrator_time
    rng = np.random.default_rng(5)
    for _ in range(20):
        up, down, d = rng.uniform(0.2, 9.0), rng.uniform(0.2, 9.0), rng.uniform(0.5, 300.0)
        s = rng.uniform(-1.0, 1.0) * math.sqrt(2 * down * d)
        t = float(double_integrator_time(d, s, up, down))
        peak = math.sqrt((2 * d * up * down + s * s * down) / (up + down))
        t_up, t_down = (peak - s) / up, peak / down
        assert t == pytest.approx(t_up + t_down, rel=1e-6)
        covered = s * t_up + up * t_up ** 2 / 2 + peak * t_down - down * t_down ** 2 / 2
        assert covered == pytest.approx(d, rel=1e-6)
        assert float(double_integrator_time(d, s, up, up)) == pytest.approx(float(double_integrator_time(d, s, up)),
                                                                            rel=1e-6)


def test_the_sailboats_straight_line_accelerations_are_the_exits_of_its_push_capsule():
    """a+ and a- along a direction: the farthest t with t e among the pushes w (the disk of
    radius W/2 about W/2 (cos beta, sin beta)) less a drag 0..D along y, found by brute force."""
    import casadi as ca
    from apf_ocp.world.fields import Wind
    from apf_ocp.world.vehicles import Sailboat
    boat = Sailboat(drag_max=2.0)
    relaxation = boat.relaxation(Wind(10.0, 130.0))
    c, R = np.array(relaxation.center), relaxation.radius
    for angle in np.radians([0.0, 45.0, 78.7, 90.0, 200.0, 300.0]):
        e = np.array([math.cos(angle), math.sin(angle)])
        up, down = (float(a) for a in boat.line_accel(ca.DM(e), relaxation))
        for sign, exit_ in ((1.0, up), (-1.0, down)):
            ts = np.linspace(0.0, 12.0, 24001)
            points = sign * ts[:, None] * e[None, :]
            # inside the capsule: some drag delta in [0, D] puts point + (0, delta) in the disk
            deltas = np.linspace(0.0, 2.0, 401)
            inside = (np.hypot(points[:, None, 0] - c[0], points[:, None, 1] + deltas[None, :] - c[1]) <= R).any(1)
            best = ts[inside].max()
            assert best - 0.02 <= exit_ <= best + 1e-3, (math.degrees(angle), sign, exit_, best)


def test_the_time_to_go_terminal_refuses_what_it_does_not_cover():
    with pytest.raises(ScenarioError) as err:
        apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml", ["hybrid.terminal='value'"])
    assert err.value.key == "hybrid.terminal"
    from apf_ocp.guidance.terminal import terminal_speed
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml", ["hybrid.terminal='time_to_go'"])
    with pytest.raises(ScenarioError) as err:
        terminal_speed(sc.replace(vehicle=dataclasses.replace(sc.vehicle, accel_max=math.inf)))
    assert err.value.key == "hybrid.terminal"


@pytest.mark.parametrize("u_max", [0, 10])
def test_the_sailboat_hybrid_on_time_to_go_captures_the_goal_at_the_first_touch_of_the_bank(u_max):
    """Table 3.1 geometry, the run ending at the first touch of the far bank: x within 1 m of
    B at no more than 0.5 m/s, within 1.10 x the OCP's t_f, its end game on the capture OCP."""
    sc = apf_ocp.load_scenario(SAILBOAT, [f"stream.u_max={u_max}", "hybrid.terminal='time_to_go'"])
    assert sc.mission.finish == "line"
    ocp = apf_ocp.solve(sc, "ocp")
    r = apf_ocp.solve(sc, "hybrid")
    assert r.status == "converged", (r.status, r.message)
    assert r.x_distance_from_goal <= 1.0 and r.final_speed <= 0.5
    assert r.t_f <= 1.10 * ocp.t_f, (r.t_f, ocp.t_f)
    assert r.counters["capture_updates"] > 0
    assert max(r.trajectory["y"]) <= sc.goal[1] - sc.mission.finish_tol + 1e-9  # it ends at the line, not past it
    apf = apf_ocp.solve(sc.replace(hybrid=dataclasses.replace(sc.hybrid, terminal="apf")), "hybrid")
    assert r.t_f < apf.t_f or apf.status != "converged"


def test_the_capture_ocp_ends_on_the_finish_line_and_its_steps_fill_one_hybrid_step():
    """Its plan's last state is the goal's point on the finish line, moving onto it at a quarter
    of speed_tol; the controls it hands out cover at least one hybrid step (whole intervals of
    T/N) and no more than the plan; its plan re-simulated with those intervals is its states."""
    from apf_ocp.guidance.capture import CROSSING_SPEED, finish_line
    from apf_ocp.guidance.hybrid import SoundRH
    sc = apf_ocp.load_scenario(SAILBOAT, ["stream.u_max=5", "hybrid.terminal='time_to_go'", "hybrid.rate_limit=0"])
    rh = SoundRH(sc)
    x, t = np.array([117.0, 192.0, 1.0, 4.0]), 14.0
    plan = rh.nlp.unpack(rh.function(x, np.zeros(rh.nlp.nw), np.zeros(rh.nlp.nw), np.zeros(rh.nlp.ng), 0, t)[2])
    left = float(rh.time_left(plan[0][-1], rh.parameters(x, t)))
    capture = rh.capture
    controls, iterations = capture.solve(capture.aim(sc, rh.parameters(x, t)),
                                         capture.guess(x, rh.nlp.pack(*plan), rh.nlp, left))
    assert controls is not None and iterations > 0
    states, relaxed, T = capture.nlp.unpack(capture.last)
    # the goal velocity is over the ground: the velocity through the water plus the current there
    ground = states[-1][2:4] + np.asarray(rh.planner.planner_current(states[-1][:2], t + T)).ravel()
    np.testing.assert_allclose(np.r_[states[-1][:2], ground],
                               [sc.goal[0], finish_line(sc), 0.0, CROSSING_SPEED * sc.mission.speed_tol], atol=1e-6)
    dt = T / capture.nlp.N
    assert all(h == pytest.approx(dt) for _, h in controls)
    assert len(controls) * dt >= min(sc.hybrid.step, T) - 1e-9 and len(controls) <= capture.nlp.N
    step = capture.nlp.stage_fn
    z = np.r_[states[0], T]
    for k in range(capture.nlp.N):
        z = np.asarray(step(z, relaxed[k], t + k * dt)).ravel()
        np.testing.assert_allclose(z[:4], states[k + 1], atol=1e-6)


def test_a_sailboat_that_cannot_make_way_towards_the_goal_is_refused():
    """Wind towards 270 deg: its push disk lies below the origin, so along the start-goal line
    (north-north-east) it can brake but not speed up: no crossing speed for the field."""
    with pytest.raises(ScenarioError) as err:
        apf_ocp.solve(apf_ocp.load_scenario(SAILBOAT, ["wind.direction_deg=270", "hybrid.terminal='time_to_go'"]),
                      "hybrid")
    assert err.value.key == "hybrid.terminal" and "speed up" in str(err.value)


def test_a_failed_capture_hands_back_to_the_fixed_horizon_nlp(monkeypatch):
    """Every capture solve fails: the fixed-horizon NLP steers, cold after the failure, and
    still captures the motorboat; each update is counted once (updates = compute.steps)."""
    from apf_ocp.guidance import capture
    monkeypatch.setattr(capture.Capture, "solve", lambda self, p, w0: (None, 3))
    sc = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml",
                               ["hybrid.terminal='time_to_go'", "hybrid.scheme='full'", "hybrid.rate_limit=0"])
    r = apf_ocp.solve(sc, "hybrid")
    c = r.counters
    assert c["capture_failures"] > 0 and c["capture_updates"] == 0
    assert r.status == "converged", r.message
    assert c["updates"] == r.compute.steps


@pytest.mark.skipif(__import__("shutil").which("cc") is None, reason="no C compiler")
def test_the_time_to_go_potential_generates_c_that_reproduces_python(tmp_path):
    from apf_ocp import codegen
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "local_minimum.toml", ["apf.attractive='time_to_go'"])
    r = apf_ocp.solve(sc, "apf")
    manifest = codegen.generate(sc, "apf", tmp_path / "ttg")
    codegen.build(manifest)
    c = codegen.run_harness(manifest)
    assert c["status"] == r.status == "converged"
    assert c["t_f"] == pytest.approx(r.t_f, abs=1e-9)
    assert c["final_state"]["x"] == pytest.approx(r.final_state["x"], abs=1e-6)


def test_currents_faster_than_the_boat_and_headings_at_rest_over_ground():
    """A 1 m/s boat in a 1.5 m/s current reaches a goal downstream in |d| / (V + U) = 4 s; a
    heading whose ground velocity is exactly zero leaves no NaN; nodes that cannot reach the goal
    are inf, not blends with the solver's placeholder (review of issue 13)."""
    finish = apf_ocp.Mission(finish="goal")
    fast = apf_ocp.Scenario(name="fast", current=apf_ocp.Uniform(1.5, 0.0), vehicle=HeadingBoat(speed=1.0),
                            start=(0.0, 0.0), goal=(10.0, 0.0), mission=finish)
    ttg = time_to_go(fast, resolution=0.5)
    assert ttg(0.0, 0.0) == pytest.approx(4.0, abs=1e-9)
    assert np.isinf(ttg.values[:, ttg.x > 10.5 + 1e-9]).all()  # downstream of the goal: no way back up
    still = apf_ocp.Scenario(name="rest", current=lambda x, y: (-0.1 * y, 0.0 * x), vehicle=HeadingBoat(speed=1.0),
                             start=(0.0, 0.0), goal=(5.0, 20.0), mission=finish)
    assert not np.isnan(time_to_go(still, resolution=0.5).values).any()
    strong = apf_ocp.load_scenario(ROOT / "problems" / "thesis" / "motorboat.toml", ["stream.u_max=10"])
    values = time_to_go(strong, resolution=2.0).values
    assert np.isinf(values).any() and values[np.isfinite(values)].max() < 300.0


def test_the_field_goes_on_rising_outside_its_box():
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "local_minimum.toml")
    ttg = time_to_go(sc)
    edge, beyond = ttg(0.0, ttg.y[0]), ttg(0.0, ttg.y[0] - 10.0)
    eps = 0.1 * ttg.resolution  # the border is smoothed over a tenth of a cell
    assert beyond == pytest.approx(edge + (math.hypot(10.0, eps) - eps) / ttg.speed, rel=1e-9)
    assert ttg(ttg.x[-1] + 10.0, 50.0) > ttg(ttg.x[-1], 50.0)


def test_the_field_is_cached_on_disk_by_the_scenarios_hash(tmp_path, monkeypatch):
    """A second scenario object with the same content loads the field (same values, no
    solve); another scenario misses; a corrupt file is solved again, not trusted."""
    from apf_ocp.zermelo.field import cached_time_to_go
    monkeypatch.setenv("APF_OCP_CACHE", str(tmp_path))
    path = ROOT / "problems" / "thesis" / "motorboat.toml"
    first = cached_time_to_go(apf_ocp.load_scenario(path), resolution=8.0)
    files = list((tmp_path / "time_to_go").glob("*.npz"))
    assert len(files) == 1 and "loaded_from" not in first.info
    again = cached_time_to_go(apf_ocp.load_scenario(path), resolution=8.0)
    assert again.info["loaded_from"] == str(files[0])
    np.testing.assert_array_equal(again.values, first.values)
    assert float(again.at()([90.0, 50.0])) == float(first.at()([90.0, 50.0]))
    other = cached_time_to_go(apf_ocp.load_scenario(path, ["stream.u_max=4"]), resolution=8.0)
    assert "loaded_from" not in other.info and len(list((tmp_path / "time_to_go").glob("*.npz"))) == 2
    files[0].write_bytes(b"not an npz")
    redone = cached_time_to_go(apf_ocp.load_scenario(path), resolution=8.0)
    assert "loaded_from" not in redone.info
    np.testing.assert_array_equal(redone.values, first.values)



def two_islands(gap, **settings):
    """problems/examples/island.toml with a second island ``gap`` [m] above the first."""
    sc = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "island.toml",
                               [f"time_to_go.{k}={v}" for k, v in settings.items()])
    return sc.replace(islands=sc.islands + (apf_ocp.Island(center=(101.0, 130.0 + gap), radius=15.0),))


def test_the_default_grid_resolves_the_narrowest_water():
    """time_to_go.resolution = 0 (the default): the box's longer side over 200, finer where
    the water is narrow (time_to_go.cells_across = 8 cells across the narrowest gap)."""
    from apf_ocp.zermelo.grid import default_bounds, grid_spacing, narrowest_water
    plain = apf_ocp.load_scenario(ROOT / "problems" / "examples" / "island.toml")
    assert narrowest_water(plain) == pytest.approx(85.0)  # island to bank: 100 - 15
    box = default_bounds(plain)
    assert grid_spacing(plain, box) == pytest.approx((box[1] - box[0]) / 200)  # 1.22 m: wide water, as before
    sc = two_islands(6.0)
    assert narrowest_water(sc) == pytest.approx(6.0, abs=1e-3)
    assert grid_spacing(sc, default_bounds(sc)) == pytest.approx(6.0 / 8, rel=1e-3)
    assert grid_spacing(two_islands(6.0, cells_across=5), box) == pytest.approx(1.2, rel=1e-3)
    assert grid_spacing(two_islands(6.0, resolution=2.0), box) == 2.0  # the key wins
    assert narrowest_water(two_islands(-10.0)) == pytest.approx(200.0 - 135.0)  # overlapping islands: no gap
    assert narrowest_water(boat(apf_ocp.Uniform(0.3, 0.1), (0.0, 0.0), (10.0, 10.0))) is None  # open water


def test_a_grid_beyond_max_cells_is_refused_when_given_and_coarsened_when_chosen():
    from apf_ocp.zermelo.grid import default_bounds, grid_spacing
    sc = two_islands(1.0)                        # 1 m gap: 0.125 m cells would be 3.1 million nodes
    box = default_bounds(sc)
    with pytest.warns(UserWarning, match="time_to_go.max_cells = 100000"):
        h = grid_spacing(sc, box)
    nodes = (round((box[1] - box[0]) / h) + 1) * (round((box[3] - box[2]) / h) + 1)
    assert 0.9e5 < nodes <= 1e5
    with pytest.raises(ScenarioError) as info:
        grid_spacing(two_islands(1.0, resolution=0.2), box)
    assert info.value.key == "time_to_go.resolution" and "time_to_go.max_cells = 100000" in info.value.problem
    assert grid_spacing(two_islands(1.0, resolution=0.2, max_cells=2_000_000), box) == 0.2


def test_the_resolution_key_sets_the_grid_and_the_cache_key(tmp_path, monkeypatch):
    """time_to_go.resolution is part of the scenario, so of the field's disk cache key."""
    from apf_ocp.zermelo.field import cached_time_to_go
    monkeypatch.setenv("APF_OCP_CACHE", str(tmp_path))
    path = ROOT / "problems" / "thesis" / "motorboat.toml"
    coarse = cached_time_to_go(apf_ocp.load_scenario(path, ["time_to_go.resolution=10"]))
    assert coarse.resolution == pytest.approx(10.0, rel=0.01)
    finer = cached_time_to_go(apf_ocp.load_scenario(path, ["time_to_go.resolution=8"]))
    assert finer.resolution == pytest.approx(8.0, rel=0.01) and "loaded_from" not in finer.info
    assert len(list((tmp_path / "time_to_go").glob("*.npz"))) == 2
    again = cached_time_to_go(apf_ocp.load_scenario(path, ["time_to_go.resolution=10"]))
    assert "loaded_from" in again.info and again.values.shape == coarse.values.shape


def test_a_long_narrow_river_gets_cells_across_its_width():
    """A ferry 5 km along a 400 m river: the box reaches two widths beyond the start and the
    goal (not half the 5 km), and the width spans at least WIDTH_CELLS cells (the longer side
    over 200 alone gave 48 m cells, 8 across)."""
    from apf_ocp.zermelo.grid import RIVER_MARGIN_WIDTHS, WIDTH_CELLS, default_bounds, grid_spacing
    sc = apf_ocp.Scenario(name="long-river", current=apf_ocp.Uniform(0.5, 0.0), width=400.0,
                          vehicle=HeadingBoat(speed=3.0), start=(100.0, 50.0), goal=(5100.0, 350.0),
                          mission=apf_ocp.Mission(finish="goal"))
    box = default_bounds(sc)
    assert box == pytest.approx((100.0 - RIVER_MARGIN_WIDTHS * 400.0, 5100.0 + RIVER_MARGIN_WIDTHS * 400.0, 0.0, 400.0))
    h = grid_spacing(sc, box)
    assert 400.0 / h >= WIDTH_CELLS - 1e-9
    ttg = time_to_go(sc)
    assert len(ttg.y) >= WIDTH_CELLS + 1
    # straight down the uniform current: the crossing of |d - c T| = V T
    d = np.array([5000.0, 300.0])
    assert ttg(100.0, 50.0) == pytest.approx(uniform_reference(np.array([0.5, 0.0]), d, speed=3.0)[0], rel=2e-3)
