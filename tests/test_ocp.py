"""The minimum-time OCP (Eq. 3.8) on the thesis crossings, checked independently.

- Table 3.1 (full model with sandbars, 30 nodes): the returned controls, held
  piecewise constant and re-integrated by the tight CVODES integrator of
  conftest (built only from Model.dynamics), must bring the boat from A at rest
  to B at rest.
- The thesis discretization: Listing B.6's closed-form recursion, re-typed here
  in NumPy from the thesis text (degrees, parabolic stream only), must carry
  the returned controls to B at rest.
- The solvers agree, a warm start from the optimum stays there, the control
  relaxation is exact (the relaxed optimum's pushes lie on the circle).
- The propagated OCP plans without the current and drifts downstream.
- The motorboat without current is the bang-bang rest-to-rest transfer:
  T = 2 sqrt(d / a_max); piecewise-constant controls on an even grid switch
  exactly at half time, so the discrete optimum is that bound.
- Bad input exits 2; the result JSON carries the OCP's controls and starts.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, strategies as st

import apf_ocp
from apf_ocp.cli.commands import main
from apf_ocp.world.fields import Wind
from apf_ocp.model.model import compile_model
from apf_ocp.ocp import PROPAGATE_SPLIT, build_ocp, guesses, relaxed_problem, solve_problem
from apf_ocp.world.vehicles import HeadingBoat, Sailboat

from conftest import MOTORBOAT_TOML, SAILBOAT_TOML, integrate_tight

SAIL = str(SAILBOAT_TOML)
MOTOR = str(MOTORBOAT_TOML)
A = np.array([80.0, 0.0])
B = np.array([120.0, 200.0])
NODES = 30
BETA_DEG, W = 130.0, 10.0
H_STREAM, U_MAX = 200.0, 10.0


# --------------------------------------------------------------------------- shared solves


@pytest.fixture(scope="module")
def table_3_1():
    """The default solve of the Table 3.1 file (scenario, Result)."""
    sc = apf_ocp.load_scenario(SAIL)
    return sc, apf_ocp.solve(sc, "ocp")


@pytest.fixture(scope="module")
def table_problem():
    """The built Table 3.1 NLP and its default optimum."""
    problem = build_ocp(apf_ocp.load_scenario(SAIL))
    best, _ = solve_problem(problem)
    return problem, best


def piecewise_controls(res):
    """The Result's sailboat controls as model units, one row per interval."""
    t = np.asarray(res.controls["t"])
    theta = np.radians(res.controls["sail_angle_deg"])
    drag = np.asarray(res.controls["drag_y"])
    return t, np.column_stack([theta, drag])


# --------------------------------------------------------------------------- 1. Table 3.1


def test_table_3_1_controls_reach_B_at_rest_in_the_true_plant(table_3_1):
    sc, res = table_3_1
    assert res.status == "converged"
    assert res.t_f <= 17.03
    t, u = piecewise_controls(res)
    assert len(t) == NODES + 1 and len(u) == NODES
    dt = res.t_f / NODES
    np.testing.assert_allclose(t, np.linspace(0.0, res.t_f, NODES + 1), rtol=0, atol=1e-12)
    model = compile_model(sc)
    x = np.array([80.0, 0.0, 0.0, 0.0])
    for row in u:
        x = integrate_tight(model, x, row, dt)
    assert np.linalg.norm(x[:2] - B) <= 0.05, x
    assert np.all(np.abs(x[2:4]) <= 0.01), x
    # the reported trajectory ends at B with no velocity through the water
    assert res.trajectory["x"][-1] == pytest.approx(B[0], abs=1e-6)
    assert res.trajectory["y"][-1] == pytest.approx(B[1], abs=1e-6)
    assert abs(res.trajectory["vx_water"][-1]) <= 1e-6 and abs(res.trajectory["vy_water"][-1]) <= 1e-6


# --------------------------------------------------------------------------- 2. thesis discretization


def listing_b6(theta_deg, Dy, tf, A=A, h=H_STREAM, U_max=U_MAX, W_max=W, Beta=BETA_DEG, Dx=0.0):
    """sailboat_con_gauss of Listing B.6, line by line (angles in degrees)."""
    N = len(theta_deg)
    theta_deg, Dy = np.asarray(theta_deg, float), np.asarray(Dy, float)
    x, y, u_sw, v_sw = [A[0]], [A[1]], [0.0], [0.0]
    dT = tf / N
    C = W_max * np.cos(np.radians(theta_deg - Beta))
    sinT = np.sin(np.radians(theta_deg))
    cosT = np.cos(np.radians(theta_deg))
    Vrm = U_max
    for i in range(N):
        u_sw.append(u_sw[i] + dT * (C[i] * cosT[i] - Dx))
        v_sw.append(v_sw[i] + dT * (C[i] * sinT[i] - Dy[i]))
        x.append(x[i] + dT * (u_sw[i] + (dT / 2) * (C[i] * cosT[i] - Dx)) + (4 * Vrm / (h ** 2)) * (
            dT ** 4 * ((Dy[i] * v_sw[i]) / 4 - (C[i] * sinT[i] * v_sw[i]) / 4)
            + h * (((C[i] * sinT[i]) / 6 - Dy[i] / 6) * dT ** 3 + (v_sw[i] * dT ** 2) / 2 + y[i] * dT)
            - dT ** 3 * (v_sw[i] ** 2 / 3 - (Dy[i] * y[i]) / 3 + (C[i] * sinT[i] * y[i]) / 3)
            - dT * y[i] ** 2
            - dT ** 5 * ((C[i] ** 2 * sinT[i] ** 2) / 20 - (C[i] * Dy[i] * sinT[i]) / 10 + Dy[i] ** 2 / 20)
            - dT ** 2 * v_sw[i] * y[i]))
        y.append(y[i] + dT * (v_sw[i] + (dT / 2) * (C[i] * sinT[i] - Dy[i])))
    return np.array(x), np.array(y), np.array(u_sw), np.array(v_sw)


def test_listing_b6_is_exact_for_the_parabolic_stream():
    """The recursion itself, against a tight integration of the parabolic-stream
    sailboat (no sandbars), so the reference is trusted before it is used."""
    from scipy.integrate import solve_ivp
    rng = np.random.default_rng(7)
    theta = rng.uniform(BETA_DEG - 90, BETA_DEG + 90, 6)
    Dy = rng.uniform(0, 2, 6)
    tf = 9.0
    x, y, u_sw, v_sw = listing_b6(theta, Dy, tf)
    s = np.array([A[0], A[1], 0.0, 0.0])
    for th, d in zip(theta, Dy):
        C = W * math.cos(math.radians(th - BETA_DEG))
        ax, ay = C * math.cos(math.radians(th)), C * math.sin(math.radians(th)) - d

        def rhs(t, z):
            return [4 * U_MAX * z[1] * (H_STREAM - z[1]) / H_STREAM ** 2 + z[2], z[3], ax, ay]
        s = solve_ivp(rhs, (0, tf / 6), s, method="DOP853", rtol=1e-13, atol=1e-12).y[:, -1]
    np.testing.assert_allclose([x[-1], y[-1], u_sw[-1], v_sw[-1]], s, rtol=0, atol=1e-8)


def test_thesis_discretization_follows_listing_b6():
    res = apf_ocp.solve(SAIL, "ocp", overrides=["ocp.discretization=thesis"])
    # the plan is the recursion's, which is not the stream: judged on the true plant, it misses
    check = res.extra["open_loop_check"]
    assert check["position_error"] > 1.0  # goal_tol
    assert res.status == "not_converged" and "thesis discretization" in res.message
    assert res.t_f <= 16.75
    theta_deg = np.asarray(res.controls["sail_angle_deg"])
    Dy = np.asarray(res.controls["drag_y"])
    assert len(theta_deg) == len(Dy) == NODES
    x, y, u_sw, v_sw = listing_b6(theta_deg, Dy, res.t_f)
    assert abs(x[-1] - B[0]) <= 1e-3 and abs(y[-1] - B[1]) <= 1e-3
    assert abs(u_sw[-1]) <= 1e-3 and abs(v_sw[-1]) <= 1e-3
    # the reported trajectory is this recursion's
    np.testing.assert_allclose(res.trajectory["x"], x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.trajectory["y"], y, rtol=0, atol=1e-6)
    assert np.all(theta_deg >= 40.0 - 1e-9) and np.all(theta_deg <= 220.0 + 1e-9)
    assert np.all(Dy >= -1e-9) and np.all(Dy <= 2.0 + 1e-9)


# --------------------------------------------------------------------------- 3. solvers


@pytest.mark.parametrize("solver", ["fatrop", "sqpmethod"])
def test_solvers_agree_with_ipopt(table_3_1, solver):
    _, ref = table_3_1
    res = apf_ocp.solve(SAIL, "ocp", overrides=[f"ocp.solver={solver}"])
    assert res.status == "converged"
    assert res.extra["solver"] == solver
    assert res.t_f == pytest.approx(ref.t_f, abs=1e-5)
    assert res.trajectory["x"][-1] == pytest.approx(B[0], abs=1e-6)
    assert res.trajectory["y"][-1] == pytest.approx(B[1], abs=1e-6)


# --------------------------------------------------------------------------- 4. warm start


def test_warm_start_from_the_optimum_stays_there(table_problem):
    problem, best = table_problem
    assert best.success
    warm, sols = solve_problem(problem, w0=best.w, lam=(best.lam_w, best.lam_g), warm=True)
    assert sols == [warm]
    assert warm.success
    assert warm.t_f == pytest.approx(best.t_f, abs=1e-7)
    assert warm.iterations <= 5
    np.testing.assert_allclose(warm.states[-1], [*B, 0.0, 0.0], atol=1e-6)


# --------------------------------------------------------------------------- 5. relaxation


SAIL_WIND = Wind(speed=W, direction_deg=BETA_DEG)


def sail_push(theta, wind=SAIL_WIND):
    c = wind.speed * np.cos(theta - wind.direction)
    return np.column_stack([c * np.cos(theta), c * np.sin(theta)])


@given(offset=st.floats(-90.0, 90.0), drag=st.floats(0.0, 2.0),
       beta=st.sampled_from([130.0, 0.0, -45.0, 270.0]), speed=st.floats(0.5, 20.0))
def test_sail_relaxation_is_exact_and_invertible(offset, drag, beta, speed):
    wind = Wind(speed=speed, direction_deg=beta)
    rel = Sailboat().relaxation(wind)
    assert rel is not None
    theta = math.radians(beta + offset)
    push = sail_push(np.array([theta]), wind)[0]
    w = np.array([push[0], push[1], drag])
    # on the circle of radius W/2 about (W/2) e(beta)
    assert abs(rel.path(w)[0]) <= 1e-12 * speed ** 2
    assert rel.radius == pytest.approx(speed / 2)
    back = rel.to_controls(w[None, :])
    assert back.shape == (1, 2)
    theta_back, drag_back = back[0]
    assert drag_back == drag
    lo, hi = Sailboat().sail_bounds(wind)
    assert lo - 1e-12 <= theta_back <= hi + 1e-12
    # the recovered angle gives the same push (always), and is the same angle
    # away from the luffing ends beta +- 90 deg, where the push vanishes
    np.testing.assert_allclose(sail_push(np.array([theta_back]), wind)[0], push, rtol=0, atol=1e-12 * speed)
    if abs(offset) < 89.9:
        assert theta_back == pytest.approx(theta, abs=1e-9)
    # same dynamics: the relaxed model in w equals the sailboat's in (theta, drag)
    state, current = np.array([1.0, 2.0, 0.3, -0.4]), (0.7, -0.1)
    f_sail = np.asarray(Sailboat().dynamics(state, [theta, drag], current, wind), float).ravel()
    f_rel = np.asarray(rel.dynamics(state, w, current), float).ravel()
    np.testing.assert_allclose(f_rel, f_sail, rtol=0, atol=1e-12 * max(1.0, speed))


@given(heading=st.floats(-math.pi + 1e-9, math.pi), speed=st.floats(0.1, 10.0))
def test_heading_relaxation_is_exact_and_invertible(heading, speed):
    rel = HeadingBoat(speed=speed).relaxation(None)
    w = np.array([speed * math.cos(heading), speed * math.sin(heading)])
    assert abs(rel.path(w)[0]) <= 1e-12 * speed ** 2
    back = rel.to_controls(w[None, :])
    assert back.shape == (1, 1)
    assert back[0, 0] == pytest.approx(heading, abs=1e-12)
    state, current = np.array([3.0, -1.0]), (0.2, 0.5)
    f_boat = np.asarray(HeadingBoat(speed=speed).dynamics(state, [heading], current, None), float).ravel()
    f_rel = np.asarray(rel.dynamics(state, w, current), float).ravel()
    np.testing.assert_allclose(f_rel, f_boat, rtol=0, atol=1e-12 * speed)


def test_relaxed_optimum_lies_on_the_circle():
    problem = build_ocp(apf_ocp.load_scenario(SAIL))
    best, _ = solve_problem(problem, starts=1)
    relaxed = relaxed_problem(problem)
    assert relaxed is not None and relaxed.nodes == problem.nodes
    assert relaxed.relaxation.controls == ("push_x", "push_y", "drag_y")
    (label, guess), = guesses(relaxed, 1)
    sol = relaxed.nlp.solve(relaxed.parameters(), guess)
    assert sol.success
    center, radius = np.array(relaxed.relaxation.center), relaxed.relaxation.radius
    assert radius == pytest.approx(W / 2)
    np.testing.assert_allclose(center, W / 2 * np.array([math.cos(math.radians(BETA_DEG)),
                                                         math.sin(math.radians(BETA_DEG))]))
    frac = np.linalg.norm(sol.controls[:, :2] - center, axis=1) / radius
    np.testing.assert_allclose(frac, 1.0, rtol=0, atol=1e-6)
    # the relaxation is exact: same minimum time as the original problem
    assert sol.t_f == pytest.approx(best.t_f, abs=1e-6)
    # and its pushes, mapped to sail angles, are feasible controls of the original problem
    controls = relaxed.relaxation.to_controls(sol.controls)
    lo, hi = Sailboat().sail_bounds(SAIL_WIND)
    assert np.all(controls[:, 0] >= lo - 1e-9) and np.all(controls[:, 0] <= hi + 1e-9)


def test_solve_problem_accepts_a_relaxed_problem():
    """build_ocp(relaxed=True) returns an OCPProblem; solving it with
    solve_problem must work (it is already convex in its controls)."""
    problem = build_ocp(apf_ocp.load_scenario(SAIL), relaxed=True)
    best, _ = solve_problem(problem, starts=1)
    assert best.success
    assert best.controls.shape == (NODES, 3)


# --------------------------------------------------------------------------- 6. propagated OCP


@pytest.fixture(scope="module")
def no_current_optimum():
    sc = apf_ocp.load_scenario(SAIL)
    return apf_ocp.solve(sc.replace(current=apf_ocp.Uniform(0.0, 0.0)), "ocp")


def test_propagated_ocp_plans_without_the_current(no_current_optimum):
    assert no_current_optimum.status == "converged"
    sc = apf_ocp.load_scenario(SAIL, ["ocp.knows_current=false"])
    res = apf_ocp.solve(sc, "ocp")
    d = res.to_dict()
    assert "plan" in d and "open_loop_check" in d
    plan = res.extra["plan"]
    assert plan["t_f"] == pytest.approx(no_current_optimum.t_f, abs=1e-6)
    # the plan itself goes to B
    assert plan["x"][-1] == pytest.approx(B[0], abs=1e-6) and plan["y"][-1] == pytest.approx(B[1], abs=1e-6)
    # what is reported is the plan applied open loop in the true stream, on the plant, which
    # ends the run by the closed loop's finish rule: the far bank (within finish_tol), well
    # downstream of B (the current is along x, so y follows the plan)
    assert 200.0 - sc.mission.finish_tol <= res.trajectory["y"][-1] <= 200.0
    assert res.trajectory["x"][-1] > 150.0
    assert res.status == "not_converged"
    # the reported run, redone with the tight integrator over its own control grid
    t, u = piecewise_controls(res)
    model = compile_model(sc)
    x = np.array([80.0, 0.0, 0.0, 0.0])
    for k, row in enumerate(u):
        x = integrate_tight(model, x, row, t[k + 1] - t[k])
    assert x[0] == pytest.approx(res.trajectory["x"][-1], abs=1e-6)
    assert x[1] == pytest.approx(res.trajectory["y"][-1], abs=1e-6)
    # the reported controls are the plan's, each interval played in PROPAGATE_SPLIT holds
    assert np.all(np.diff(t)[:-1] == pytest.approx(plan["t_f"] / len(plan["x"][1:]) / PROPAGATE_SPLIT, rel=1e-9))
    # the open-loop check plays the whole plan: it ends on the far bank's line, y = 200
    assert d["open_loop_check"]["final_state"][1] == pytest.approx(200.0, abs=1e-4)


def test_build_ocp_override_plans_like_the_file_override():
    """build_ocp(scenario, knows_current=False) is documented as the same OCP as the
    scenario with ocp.knows_current = false; solve_problem must find the same plan."""
    via_file = build_ocp(apf_ocp.load_scenario(SAIL, ["ocp.knows_current=false"]))
    ref, _ = solve_problem(via_file)
    via_kw = build_ocp(apf_ocp.load_scenario(SAIL), knows_current=False)
    assert via_kw.settings.knowledge_scale == 0.0
    best, _ = solve_problem(via_kw)
    assert best.success
    assert best.t_f == pytest.approx(ref.t_f, abs=1e-6)


# --------------------------------------------------------------------------- 7. motorboat


D_MOTOR = math.hypot(40.0, 200.0)


def test_motorboat_without_current_is_bang_bang():
    res = apf_ocp.solve(MOTOR, "ocp", overrides=["stream.u_max=0", "ocp.nodes=60"])
    a_max = 1.0
    T = 2.0 * math.sqrt(D_MOTOR / a_max)  # accelerate half way, brake half way
    assert res.status == "converged"
    assert T - 1e-6 <= res.t_f <= T * 1.005
    a = np.column_stack([res.controls["accel_x"], res.controls["accel_y"]])
    assert len(a) == 60
    assert np.max(np.linalg.norm(a, axis=1)) <= a_max + 1e-6


def test_motorboat_in_the_stream_respects_the_crossing_bound():
    res = apf_ocp.solve(MOTOR, "ocp", overrides=["stream.u_max=5", "ocp.nodes=60"])
    assert res.status == "converged"
    # the current is along x only: y'' = a_y with |a_y| <= 1, rest to rest over 200 m
    assert res.t_f >= 2.0 * math.sqrt(200.0 / 1.0) - 1e-6
    a = np.column_stack([res.controls["accel_x"], res.controls["accel_y"]])
    assert np.max(np.linalg.norm(a, axis=1)) <= 1.0 + 1e-6
    assert res.trajectory["x"][-1] == pytest.approx(120.0, abs=1e-6)
    assert res.trajectory["y"][-1] == pytest.approx(200.0, abs=1e-6)


# --------------------------------------------------------------------------- 8. bad input


@pytest.mark.parametrize("override, key, words", [
    ("ocp.nodes=1", "ocp.nodes", "at least 2"),
    ('ocp.solver="bogus"', "ocp.solver", "ipopt"),
    ('ocp.solver="ipop"', "ocp.solver", "did you mean 'ipopt'"),
    ('ocp.knows_current="half"', "ocp.knows_current", "half"),
])
def test_bad_ocp_settings_name_the_key(override, key, words):
    with pytest.raises(apf_ocp.ScenarioError) as info:
        apf_ocp.load_scenario(SAIL, [override])
    assert info.value.key == key
    assert key in str(info.value) and words in str(info.value)


def test_cli_rejects_zero_nodes_without_traceback():
    proc = subprocess.run([sys.executable, "-m", "apf_ocp", "solve", SAIL, "--method", "ocp",
                           "--set", "ocp.nodes=0"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "error:" in proc.stderr and "ocp.nodes" in proc.stderr


# --------------------------------------------------------------------------- 9. result JSON


def test_result_json_for_ocp(tmp_path):
    out = tmp_path / "ocp.json"
    nodes = 12
    code = main(["solve", SAIL, "--method", "ocp", "--set", f"ocp.nodes={nodes}", "--json", str(out),
                 "--quiet"])
    data = json.loads(out.read_text())
    assert code == (0 if data["converged"] else 1)
    assert data["method"] == "ocp"
    controls = data["controls"]
    assert len(controls["t"]) == nodes + 1
    assert set(controls) == {"t", "sail_angle_deg", "drag_y"}
    for name in ("sail_angle_deg", "drag_y"):
        assert len(controls[name]) == nodes
    assert controls["t"][0] == 0.0 and controls["t"][-1] == pytest.approx(data["t_f"])
    assert isinstance(data["starts"], list) and data["starts"]
    for s in data["starts"]:
        assert {"guess", "t_f", "success", "iterations", "solve_s", "status"} <= set(s)
    assert data["compute"]["build_s"] > 0 and data["compute"]["solve_s"] > 0
    assert data["settings"]["ocp"]["nodes"] == nodes
    assert "plan" in data and "open_loop_check" in data


@pytest.mark.parametrize("sets, key, words", [
    (["wind.speed=1e-20"], "wind.speed", "too little to sail with"),
    (["stream.sandbars=[]", "stream.u_max=1e9"], "stream", "faster than mission.max_speed"),
])
def test_a_problem_no_boat_could_sail_is_bad_input(sets, key, words):
    """Found by the fuzzed files: fatrop never returned on these (a vanishing wind, a current
    of 1e8 m/s); they are bad input, named, before any NLP is built."""
    sc = apf_ocp.load_scenario(SAIL, sets + ["ocp.solver='fatrop'"])
    with pytest.raises(apf_ocp.ScenarioError, match=words) as err:
        apf_ocp.solve(sc, "ocp")
    assert err.value.key == key
