"""Currents and winds that change in time and come from data (issue 12): the
minimum time in a uniform time-varying current against its root-solved value,
gridded data against the analytic field it samples, exact B-spline derivatives,
a forecast planner, the grid's border, the reader's errors, and C from gridded data."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.world import datasets
from apf_ocp.world import fields as F
from apf_ocp.cli.commands import main
from apf_ocp.errors import ScenarioError
from apf_ocp.guidance.continuous import continuous_control_function, control_model
from apf_ocp.world.gridded import GridField, read_grid
from apf_ocp.scenario.settings import Mission, OCPSettings
from apf_ocp.world.vehicles import HeadingBoat, Motorboat, Sailboat

xr = pytest.importorskip("xarray")  # the [data] extra; [test] includes it, so CI runs all of this

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "problems" / "data"
EXAMPLES = ROOT / "problems" / "examples"
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"

# the uniform, time-varying current w(t) = (A + B sin(W t), C cos(W t)) [m/s]
A, B, C, OMEGA = 0.4, 0.3, 0.25, 2 * math.pi / 30.0
U_EXPR, V_EXPR = f"{A} + {B}*sin({OMEGA}*t)", f"{C}*cos({OMEGA}*t)"
SPEED, START, GOAL = 1.5, (0.0, 0.0), (60.0, 40.0)


def drift(T):
    """The integral of w(t) over [0, T] [m]."""
    return np.array([A * T + B * (1 - math.cos(OMEGA * T)) / OMEGA, C * math.sin(OMEGA * T) / OMEGA])


def zermelo_time() -> float:
    """The root of |B - A - int_0^T w dt| = V T (bisection): with a uniform current
    the optimal heading is constant, so the still-water path is a straight line."""
    d = np.subtract(GOAL, START)
    f = lambda T: np.linalg.norm(d - drift(T)) - SPEED * T  # noqa: E731
    lo, hi = 1e-6, 1000.0
    assert f(lo) > 0 > f(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def uniform_scenario(current):
    return apf_ocp.Scenario(name="uniform-w(t)", current=current, vehicle=HeadingBoat(speed=SPEED), start=START,
                            goal=GOAL, mission=Mission(finish="goal"), ocp=OCPSettings(nodes=100))


def write_uniform_grid(path):
    ts = np.arange(0.0, 120.0 + 1e-9, 1.0)
    xs, ys = np.linspace(-40.0, 120.0, 5), np.linspace(-40.0, 100.0, 5)
    T, _, _ = np.meshgrid(ts, ys, xs, indexing="ij")
    u, v = A + B * np.sin(OMEGA * T), C * np.cos(OMEGA * T)
    xr.Dataset({"uo": (("time", "y", "x"), u, {"units": "m s-1"}), "vo": (("time", "y", "x"), v, {"units": "m/s"})},
               coords={"time": ("time", ts / 60.0, {"units": "minutes since 2026-12-16"}),
                       "y": ("y", ys, {"units": "m"}), "x": ("x", xs / 1000.0, {"units": "km"})}
               ).to_netcdf(path, engine="scipy")
    return path


def test_uniform_time_varying_current_from_an_expression_in_t():
    T = zermelo_time()
    r = apf_ocp.solve(uniform_scenario(F.ExpressionField(U_EXPR, V_EXPR)), "ocp")
    assert r.status == "converged"
    assert r.t_f == pytest.approx(T, rel=1e-6)
    heading = np.asarray(r.controls["heading_deg"])
    assert np.ptp(heading) < 1e-4  # constant, as Zermelo's uniform-current solution
    # the heading points the still-water velocity along B - A - drift(T)
    aim = np.subtract(GOAL, START) - drift(T)
    assert heading[0] == pytest.approx(math.degrees(math.atan2(aim[1], aim[0])), abs=1e-3)


def test_uniform_time_varying_current_from_a_netcdf_grid(tmp_path):
    grid = read_grid(write_uniform_grid(tmp_path / "w.nc"))  # uo/vo, time in minutes, x in km: all converted
    assert grid.describe_extent() == "x in [-40, 120] m, y in [-40, 100] m, t in [0, 120] s"
    r = apf_ocp.solve(uniform_scenario(grid), "ocp")
    assert r.status == "converged"
    assert r.t_f == pytest.approx(zermelo_time(), rel=1e-3)


def test_time_in_expressions_callables_and_the_model():
    sc = uniform_scenario(lambda x, y, t: (0.1 * x + ca.sin(t), y * t))
    m = apf_ocp.compile_model(sc, knowledge_scale=1.0)
    assert not m.steady
    np.testing.assert_allclose(np.asarray(m.current([2.0, 3.0], 0.5)).ravel(), [0.2 + math.sin(0.5), 1.5])
    np.testing.assert_allclose(np.asarray(m.planner_current_rate([2.0, 3.0], 0.5)).ravel(), [math.cos(0.5), 3.0])
    steady = apf_ocp.compile_model(uniform_scenario(lambda x, y: (0.1 * x, 0.0 * y)))
    assert steady.steady
    with pytest.raises(ScenarioError, match="unknown name 'tau'"):
        F.ExpressionField("sin(tau)", "0")


def test_the_plant_integrates_the_time_varying_current():
    """A heading boat drifting (heading into a wall of zero effect: speed along x) for 10 s
    lands where x(0) + V t + int w dt says (RK4 error far below 1e-9 m)."""
    sc = uniform_scenario(F.ExpressionField(U_EXPR, V_EXPR))
    m = apf_ocp.compile_model(sc)
    x = np.array([0.0, 0.0])
    for k in range(100):
        x = np.asarray(m.step(x, [0.0], 0.1, 0.1 * k)).ravel()
    np.testing.assert_allclose(x, np.array([SPEED * 10.0, 0.0]) + drift(10.0), atol=1e-9)


def test_continuous_control_compensates_the_currents_time_derivative():
    """Eq. 3.13 asks for a ground acceleration; the thrust plus dU/dt (J = 0 in a
    uniform current) must give exactly that."""
    sc = apf_ocp.Scenario(name="w(t)", current=F.ExpressionField(U_EXPR, V_EXPR), vehicle=Motorboat(accel_max=5.0),
                          start=(0.0, 0.0), goal=(60.0, 40.0))
    model = control_model(sc)
    kd = 1.7
    fn = continuous_control_function(model, kd)
    for t, x in ((3.0, [5.0, 2.0, 0.3, -0.1]), (11.0, [20.0, 30.0, -0.5, 0.8])):
        a = np.asarray(fn(x, t)[0]).ravel()
        w = np.array([A + B * math.sin(OMEGA * t), C * math.cos(OMEGA * t)])
        dwdt = np.array([B * OMEGA * math.cos(OMEGA * t), -C * OMEGA * math.sin(OMEGA * t)])
        rdot = np.asarray(x[2:]) + w
        grad = np.asarray(model.grad_phi(x[:2])).ravel()
        H = np.asarray(model.hess_phi(x[:2]))
        np.testing.assert_allclose(a + dwdt, -H @ rdot - kd * (grad + rdot), rtol=1e-12, atol=1e-12)


def test_gridded_table_3_1_gives_the_analytic_optimum_and_apf_path():
    analytic = apf_ocp.load_scenario(SAILBOAT)
    gridded = apf_ocp.load_scenario(EXAMPLES / "sailboat_table_3_1_gridded.toml")
    assert apf_ocp.solve(gridded, "ocp").t_f == pytest.approx(apf_ocp.solve(analytic, "ocp").t_f, abs=1e-3)
    a, g = apf_ocp.solve(analytic, "apf"), apf_ocp.solve(gridded, "apf")
    assert g.status == a.status
    assert len(a.trajectory["x"]) == len(g.trajectory["x"])
    gap = np.hypot(np.subtract(a.trajectory["x"], g.trajectory["x"]), np.subtract(a.trajectory["y"], g.trajectory["y"]))
    assert gap.max() <= 0.05


def test_bspline_derivatives_are_exact_and_linear_has_no_curvature():
    xs, ys = np.arange(0.0, 100.0 + 1e-9, 2.0), np.arange(0.0, 60.0 + 1e-9, 2.0)
    Y, X = np.meshgrid(ys, xs, indexing="ij")
    u, v = np.sin(X / 20.0) * np.cos(Y / 15.0), 0.3 * np.cos(X / 25.0)
    r = ca.SX.sym("r", 2)
    for method in ("bspline", "linear"):
        grid = GridField(xs, ys, u, v, method=method)
        uv = ca.vertcat(*grid.velocity(r[0], r[1], 0.0))
        J, H = ca.Function("J", [r], [ca.jacobian(uv, r)]), ca.Function("H", [r], [ca.hessian(uv[0], r)[0]])
        value = ca.Function("uv", [r], [uv])
        np.testing.assert_allclose(np.asarray(value([xs[7], ys[5]])).ravel(), [u[5, 7], v[5, 7]], atol=1e-12)
        p = (41.3, 27.9)
        exact_J = [[math.cos(p[0] / 20) / 20 * math.cos(p[1] / 15), -math.sin(p[0] / 20) * math.sin(p[1] / 15) / 15],
                   [-0.3 * math.sin(p[0] / 25) / 25, 0.0]]
        exact_H = [[-math.sin(p[0] / 20) / 400 * math.cos(p[1] / 15), -math.cos(p[0] / 20) * math.sin(p[1] / 15) / 300],
                   [-math.cos(p[0] / 20) * math.sin(p[1] / 15) / 300, -math.sin(p[0] / 20) * math.cos(p[1] / 15) / 225]]
        if method == "bspline":
            np.testing.assert_allclose(np.asarray(J(p)), exact_J, atol=1e-6)
            np.testing.assert_allclose(np.asarray(H(p)), exact_H, atol=1e-4)
        else:
            np.testing.assert_allclose(np.asarray(J(p)), exact_J, atol=5e-3)  # a secant of the cell
            assert np.all(np.diag(np.asarray(H(p))) == 0.0)


def test_the_hybrid_planning_on_a_20_percent_wrong_forecast_captures_the_goal():
    sc = apf_ocp.load_scenario(EXAMPLES / "tidal_ferry.toml")
    m = apf_ocp.compile_model(sc, knowledge_scale=1.0)
    truth = float(m.current([175.0, 100.0], 0.0)[0])
    believed = float(m.planner_current([175.0, 100.0], 0.0)[0])
    phase = lambda t: math.cos(2 * math.pi * t / datasets.M2_PERIOD_S)  # noqa: E731
    assert believed / truth == pytest.approx(1.2 * phase(3600 - 1800) / phase(3600), rel=1e-3)  # 20% over, 30 min late
    r = apf_ocp.solve(sc, "hybrid")
    assert r.status == "converged"
    assert r.x_distance_from_goal <= 0.5
    assert r.final_speed <= 0.5
    ocp = apf_ocp.solve(sc, "ocp")  # the plan on the forecast, played on the truth: it misses
    assert ocp.x_distance_from_goal > 1.0


def test_a_goal_outside_the_grid_exits_2_naming_the_extent(tmp_path, capsys):
    out = tmp_path / "r.json"
    code = main(["solve", str(EXAMPLES / "double_gyre.toml"), "--method", "apf", "--set", "mission.goal=[1200, 100]",
                 "--json", str(out)])
    assert code == 2
    err = capsys.readouterr().err
    assert "mission.goal" in err and "x in [0, 1000] m, y in [0, 500] m, t in [0, 3600] s" in err
    assert "Traceback" not in err and not out.exists()


def test_a_path_that_leaves_the_grid_ends_there_or_is_clamped():
    sc = apf_ocp.load_scenario(EXAMPLES / "double_gyre.toml")
    r = apf_ocp.solve(sc, "continuous")
    assert r.status == "left_grid"
    assert "left the gridded data" in r.message and "outside the data's [0, 1000]" in r.message
    assert max(r.trajectory["x"]) <= 1000.0
    clamped = apf_ocp.solve(apf_ocp.load_scenario(EXAMPLES / "double_gyre.toml", ["stream.outside='clamp'",
                                                                                 "mission.t_max=400"]), "continuous")
    assert clamped.status != "left_grid"
    assert max(clamped.trajectory["x"]) > 1000.0


def test_a_time_varying_wind_drives_the_sailboat():
    wind = F.Wind(10.0, 130.0, speed_expr="10 + 2*sin(t/5)", direction_expr="130 + 0.1*y")
    sc = apf_ocp.Scenario(name="gusty", current=F.Uniform(0.0, 0.0), vehicle=Sailboat(), start=(80.0, 0.0),
                          goal=(120.0, 200.0), wind=wind, width=200.0)
    m = apf_ocp.compile_model(sc)
    assert not m.steady
    x, u, t = [10.0, 50.0, 0.0, 0.0], [1.0, 0.5], 3.0
    W, beta = 10 + 2 * math.sin(t / 5), math.radians(130 + 5.0)
    push = W * math.cos(u[0] - beta)
    np.testing.assert_allclose(np.asarray(m.dynamics(x, u, t)).ravel(),
                               [0.0, 0.0, push * math.cos(u[0]), push * math.sin(u[0]) - u[1]], rtol=1e-12)
    assert sc.vehicle.relaxation(sc.wind) is None  # a varying wind has no single push circle
    r = apf_ocp.solve(sc, "ocp")
    assert r.status == "converged"


def test_wind_from_data_defaults_its_reference_to_the_start(tmp_path):
    xs, ys = np.linspace(0.0, 200.0, 5), np.linspace(0.0, 200.0, 5)
    u, v = np.full((5, 5), -3.0), np.full((5, 5), 4.0)  # 5 m/s towards 126.87 deg
    xr.Dataset({"u": (("y", "x"), u), "v": (("y", "x"), v)}, coords={"y": ys, "x": xs}).to_netcdf(
        tmp_path / "wind.nc", engine="scipy")
    data = apf_ocp.scenario.scenario_file.read_toml(SAILBOAT)
    data["wind"] = {"data": str(tmp_path / "wind.nc")}
    sc = apf_ocp.scenario_from_dict(data, str(tmp_path / "s.toml"))
    assert sc.wind.speed == pytest.approx(5.0) and sc.wind.direction_deg == pytest.approx(126.8698976, rel=1e-9)


@pytest.mark.parametrize("edit, key, words", [
    (lambda d: d["stream"].update(data="nowhere.nc"), "stream.data", "no such file"),
    (lambda d: d["stream"].update(variables=["speed", "v"]), "stream.variables", "has no variable 'speed'"),
    (lambda d: d["stream"].update(interpolation="cubic"), "stream.interpolation", "cubic"),
    (lambda d: d["stream"].update(profile="uniform"), "stream.data", "replaces the 'uniform' profile"),
    (lambda d: d["stream"].update(time_offset=1e6), "stream.time_offset", "time span"),
    (lambda d: d.update(planner={"stream": {"data": "nowhere.nc"}}), "planner.stream.data", "no such file"),
    (lambda d: d["mission"].update(start=[-10.0, 250.0]), "mission.start", "outside gridded data"),
], ids=["file", "variable", "interpolation", "profile", "time-offset", "planner", "start"])
def test_bad_gridded_input_names_the_key(edit, key, words):
    data = apf_ocp.scenario.scenario_file.read_toml(EXAMPLES / "double_gyre.toml")
    edit(data)
    with pytest.raises(ScenarioError) as err:
        apf_ocp.scenario_from_dict(data, str(EXAMPLES / "double_gyre.toml"))
    assert err.value.key == key and words in str(err.value)


def test_the_reader_rejects_what_it_cannot_use(tmp_path):
    xs, ys = np.linspace(0.0, 10.0, 6), np.linspace(0.0, 10.0, 6)
    def write(name, u, **coords):
        ds = xr.Dataset({"u": (("y", "x"), u), "v": (("y", "x"), np.zeros_like(u))},
                        coords={"y": coords.get("y", ("y", ys, {"units": "m"})), "x": coords.get("x", ("x", xs))})
        ds.to_netcdf(tmp_path / name, engine="scipy")
        return tmp_path / name
    with pytest.raises(ScenarioError, match="project the data to metres"):
        read_grid(write("deg.nc", np.ones((6, 6)), x=("x", xs, {"units": "degrees_east"})))
    holes = np.ones((6, 6))
    holes[2, 3] = np.nan
    with pytest.raises(ScenarioError, match="1 missing or non-finite"):
        read_grid(write("nan.nc", holes))
    with pytest.raises(ScenarioError, match="needs at least 4"):
        read_grid(write("short.nc", np.ones((3, 6)), y=("y", ys[:3])))
    flipped = read_grid(write("down.nc", np.arange(36.0).reshape(6, 6), y=("y", ys[::-1])))  # y stored descending
    assert flipped.y[0] == 0.0 and flipped.u[0, 0] == 30.0


def test_the_shipped_sample_data_are_what_the_writer_writes(tmp_path):
    """The shipped files are the writer's formulas sampled again, to the rounding of the
    stored type: NumPy's sin, cos and exp differ in the last bits between SIMD paths
    (AVX-512, AVX2, ...), and a float64 value a few ulps off can round to the
    neighbouring float32.  So each value may differ by a few ulps of its type, relative,
    or of the field's largest magnitude near zero (where sin(pi) ~ 1e-16 is noise)."""
    datasets.write_samples(tmp_path)
    for name in datasets.SAMPLES:
        shipped, fresh = (xr.open_dataset(p / name, engine="scipy", decode_times=False) for p in (DATA, tmp_path))
        with shipped, fresh:
            for var in ("u", "v"):
                a, b = shipped[var].values, fresh[var].values
                assert a.dtype == b.dtype and a.shape == b.shape
                eps = np.finfo(a.dtype).eps
                scale = max(float(np.max(np.abs(b))), 1.0)
                np.testing.assert_allclose(a, b, rtol=4 * eps, atol=4 * eps * scale, err_msg=f"{name}: {var}")
            for coord in shipped.coords:  # grids from arange / linspace
                np.testing.assert_allclose(shipped[coord].values, fresh[coord].values, rtol=1e-12, atol=0)
        assert (DATA / name).stat().st_size < 1e6


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_generated_c_runs_on_gridded_data(tmp_path):
    """The B-spline interpolant generates C: the APF harness on the gridded Table 3.1 field
    reproduces the Python run."""
    from apf_ocp import codegen
    sc = apf_ocp.load_scenario(EXAMPLES / "sailboat_table_3_1_gridded.toml")
    r = apf_ocp.solve(sc, "apf")
    manifest = codegen.generate(sc, "apf", tmp_path / "apf-grid")
    codegen.build(manifest)
    c = codegen.run_harness(manifest)
    assert c["t_f"] == pytest.approx(r.t_f, abs=1e-9)
    assert c["final_state"]["x"] == pytest.approx(r.final_state["x"], abs=1e-6)


def test_the_hybrid_plans_with_the_current_at_the_future_times_of_its_horizon():
    """The RH update at time t plans in U(x, y, t + s): its plan, re-simulated on the planner's
    own model from time t (8 RK4 substeps per interval), ends where the NLP says; the same
    state at another time gives another plan."""
    from apf_ocp.guidance.hybrid import SoundRH
    sc = apf_ocp.Scenario(name="w(t)", current=F.ExpressionField("2*sin(2*pi*t/20)", "0.5*cos(2*pi*t/20)"),
                          vehicle=Motorboat(accel_max=1.0), start=(0.0, 0.0), goal=(40.0, 60.0),
                          mission=Mission(finish="goal"))
    sc = sc.replace(hybrid=apf_ocp.HybridSettings(current_knowledge="full"))
    rh = SoundRH(sc)
    x0 = np.array([10.0, 20.0, 0.5, 0.5])
    zeros = (np.zeros(rh.nlp.nw), np.zeros(rh.nlp.nw), np.zeros(rh.nlp.ng))
    plans = {}
    for t in (0.0, 5.0):
        out = rh.function(x0, *zeros, 0, t)
        assert int(out[5]) == 1
        states, controls, T = rh.nlp.unpack(np.asarray(out[2]).ravel())
        x, h = x0.copy(), T / rh.nlp.N
        for k, u in enumerate(controls):
            x = np.asarray(rh.planner.planner_step(x, u, h, t + k * h)).ravel()
        np.testing.assert_allclose(x, states[-1], atol=1e-4)  # the NLP's 2 RK4 substeps against 8
        plans[t] = states[-1]
    assert np.linalg.norm(plans[0.0][:2] - plans[5.0][:2]) > 0.1


def test_the_sailboat_hybrid_in_a_varying_wind_is_bad_input():
    wind = F.Wind(10.0, 130.0, speed_expr="10 + 2*sin(t/5)")
    sc = apf_ocp.Scenario(name="gusty", current=F.Uniform(0.0, 0.0), vehicle=Sailboat(), start=(80.0, 0.0),
                          goal=(120.0, 200.0), wind=wind, width=200.0)
    with pytest.raises(ScenarioError, match="steady, uniform wind") as err:
        apf_ocp.solve(sc, "hybrid")
    assert err.value.key == "wind"


def test_review_findings_on_callables_coordinates_hashes_and_divergence(tmp_path):
    """A callable (x, y, k=2) stays steady and a casadi.Function current still works; a
    non-monotonic coordinate is rejected; a linear field on a stretched axis is reproduced;
    two forecasts that differ hash differently; a NaN state is not 'off the grid'."""
    from apf_ocp.codegen.manifest import export_hash, CodegenSettings
    from apf_ocp.world.domain import left_grids
    r = ca.SX.sym("r", 2)
    for current in (lambda x, y, k=2.0: (k * 0.1 + 0.0 * x, 0.0 * y),
                    ca.Function("c", [r[0], r[1]], [0.2 + 0.0 * r[0], 0.0 * r[1]])):
        m = apf_ocp.compile_model(uniform_scenario(current))
        assert m.steady and float(m.current([1.0, 2.0], 5.0)[0]) == pytest.approx(0.2)
    xs = np.array([0.0, 10.0, 20.0, 40.0, 30.0, 50.0])
    ds = xr.Dataset({"u": (("y", "x"), np.ones((4, 6))), "v": (("y", "x"), np.zeros((4, 6)))},
                    coords={"y": np.arange(4.0), "x": xs})
    ds.to_netcdf(tmp_path / "zigzag.nc", engine="scipy")
    with pytest.raises(ScenarioError, match="strictly increasing"):
        read_grid(tmp_path / "zigzag.nc")
    stretched = np.array([0.0, 1.0, 2.0, 4.0, 8.0, 16.0])
    Y, X = np.meshgrid(np.arange(5.0), stretched, indexing="ij")
    g = GridField(stretched, np.arange(5.0), X.copy(), 0 * X)
    assert float(g.velocity(12.0, 2.0, 0.0)[0]) == pytest.approx(12.0, abs=1e-9)
    base = uniform_scenario(F.ExpressionField("0.1", "0")).replace(apf=apf_ocp.APFSettings(current_knowledge="full"))
    a, b = (base.replace(planner_current=lambda x, y, s=s: (s + 0.0 * x, 0.0 * y)) for s in (0.5, -3.0))
    assert export_hash(a, "apf", CodegenSettings()) != export_hash(b, "apf", CodegenSettings())
    grid = GridField(np.linspace(0, 10, 5), np.linspace(0, 10, 5), np.ones((5, 5)), np.zeros((5, 5)))
    assert left_grids([grid], np.array([[np.nan, 5.0], [2.0, 5.0]]), [0.0, 0.0]) == (-1, "")


def test_the_banded_collocation_solve_is_lapacks_and_reproduces_a_cubic():
    """world.splines.banded_solve (elimination within the band, no pivoting) against LAPACK on the
    not-a-knot collocation matrices of uneven axes, and the spline through a cubic's samples is
    that cubic (not-a-knot ends reproduce cubics exactly)."""
    from apf_ocp.world.splines import banded_solve, basis_matrix, not_a_knot, pad_axis, spline_function
    rng = np.random.default_rng(3)
    for n in (4, 5, 9, 60):
        axis = pad_axis(np.cumsum(rng.uniform(0.5, 1.5, n)))
        A, B = basis_matrix(not_a_knot(axis), axis), rng.normal(size=(len(axis), 7))
        assert np.allclose(banded_solve(A, B), np.linalg.solve(A, B), rtol=1e-12, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        banded_solve(np.array([[0.0, 1.0], [1.0, 0.0]]), np.ones((2, 1)))
    x, y = np.linspace(-2.0, 3.0, 11), np.linspace(0.0, 4.0, 9)
    X, Y = np.meshgrid(x, y, indexing="ij")
    cubic = lambda a, b: 0.5 * a ** 3 - a * b ** 2 + 2 * b ** 3 - a + 1.0  # noqa: E731
    f = spline_function("cubic", [x, y], [cubic(X, Y)])
    for p in ((0.37, 1.11), (-1.9, 3.95), (2.5, 0.2)):
        assert abs(float(f(p)) - cubic(*p)) <= 1e-9 * (1 + abs(cubic(*p)))
