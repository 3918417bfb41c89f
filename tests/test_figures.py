"""Figures (issue 15): the world drawn under every path (flow with a colorbar, banks,
islands, sandbars, obstacles, wind, start and goal, each in the legend), runaway paths
clipped and said so, time histories with the thrust limit, animations with their
frames, several methods from one solve, saved results drawn again."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import apf_ocp  # noqa: E402
from apf_ocp.cli.commands import main  # noqa: E402
from apf_ocp.figures.world import draw_world, fit_axes  # noqa: E402
from apf_ocp.figures.plots import history_rows, plot_trajectories  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAILBOAT = ROOT / "problems" / "thesis" / "sailboat_table_3_1.toml"
MOTORBOAT = ROOT / "problems" / "thesis" / "motorboat.toml"
EXAMPLES = ROOT / "problems" / "examples"


@pytest.fixture(scope="module")
def sailboat_runs():
    sc = apf_ocp.load_scenario(SAILBOAT)
    return sc, [apf_ocp.solve(sc, "apf"), apf_ocp.solve(sc, "ocp")]


def legend_labels(ax):
    return ax.get_legend_handles_labels()[1]


def test_the_world_has_its_parts_in_the_legend_and_a_colorbar(sailboat_runs):
    sc, runs = sailboat_runs
    fig, ax = plt.subplots()
    draw_world(ax, sc, runs)
    labels = legend_labels(ax)
    for part in ("bank", "sandbar (1 sigma)", "wind 10 m/s, 130 deg", "start A", "goal B"):
        assert labels.count(part) == 1, part
    assert f"ocp: converged, t_f = {runs[1].t_f:.2f} s" in labels
    assert f"apf: {runs[0].status}, t_f = {runs[0].t_f:.2f} s" in labels
    bars = [a for a in fig.axes if a is not ax]
    assert len(bars) == 1 and "current speed [m/s]" in bars[0].get_ylabel()
    assert ax.get_ylim()[0] < 0 < 200 < ax.get_ylim()[1]  # both banks in view
    plt.close(fig)


@pytest.mark.parametrize("name, part", [("island.toml", "island"), ("local_minimum.toml", "obstacle (APF)")])
def test_islands_and_obstacles_are_drawn_and_named(name, part):
    sc = apf_ocp.load_scenario(EXAMPLES / name)
    fig, ax = plt.subplots()
    draw_world(ax, sc, [])
    assert legend_labels(ax).count(part) == 1
    plt.close(fig)


def test_still_water_has_no_colorbar_and_a_time_varying_current_is_drawn_at_its_time():
    sc = apf_ocp.load_scenario(MOTORBOAT, ["stream.u_max=0"])
    fig, ax = plt.subplots()
    draw_world(ax, sc, [])
    assert len(fig.axes) == 1
    plt.close(fig)
    tidal = apf_ocp.load_scenario(EXAMPLES / "tidal_ferry.toml")
    fig, ax = plt.subplots()
    draw_world(ax, tidal, [], t=1800.0)
    assert "at t = 1800 s" in fig.axes[-1].get_ylabel()
    plt.close(fig)


def test_a_runaway_path_is_clipped_and_the_title_says_so(sailboat_runs, tmp_path):
    sc, runs = sailboat_runs
    away = copy.deepcopy(runs[0])
    away.trajectory["x"] = list(np.asarray(away.trajectory["x"]) * 40.0)  # off to 6000 m
    (x0, x1), _, clipped = fit_axes(sc, [runs[1], away], ["ocp", "apf"])
    assert clipped == ["apf"] and x1 - x0 < 700
    path = plot_trajectories(sc, [runs[1], away], tmp_path / "away.png")
    assert Path(path).stat().st_size > 20_000


def test_time_histories_have_the_controls_and_the_thrust_against_its_limit():
    sc = apf_ocp.load_scenario(MOTORBOAT)
    rows = {name: (t, v, limit) for name, t, v, limit in history_rows(apf_ocp.solve(sc, "hybrid"), sc)}
    assert set(rows) == {"speed over ground [m/s]", "accel_x", "accel_y", "thrust |a| [m/s^2]"}
    t, v, limit = rows["thrust |a| [m/s^2]"]
    assert limit == 1.0 and v.max() <= 1.0 + 1e-6 and len(t) == len(v)


def test_an_animation_of_a_current_that_changes_in_time_redraws_its_flow_each_frame(tmp_path):
    """The tidal strait's current is an expression of t: every frame replaces the flow's
    artists (the contour set once, though it is also among the axes' collections), the GIF
    has its frames and no temporary file is left."""
    from PIL import Image
    from apf_ocp.figures.animate import animate
    sc = apf_ocp.load_scenario(EXAMPLES / "tidal_strait.toml", ["ocp.nodes=10"])
    out = animate(sc, [apf_ocp.solve(sc, "ocp")], tmp_path / "strait.gif", max_frames=4)
    assert out["frames"] == 4
    with Image.open(tmp_path / "strait.gif") as im:
        assert im.n_frames == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["strait.gif"]


def test_an_animation_has_its_frames_and_the_hybrid_records_its_plans(tmp_path):
    from PIL import Image
    from apf_ocp.figures.animate import animate
    sc = apf_ocp.load_scenario(MOTORBOAT)
    hybrid = apf_ocp.solve(sc, "hybrid")
    plans = hybrid.extra["plans"]
    assert len(plans) == hybrid.counters["updates"] - hybrid.counters["nlp_failures"]
    assert plans[0]["x"][0] == pytest.approx(sc.start[0]) and len(plans[0]["x"]) == sc.hybrid.nodes + 1
    out = animate(sc, [hybrid, apf_ocp.solve(sc, "ocp")], tmp_path / "run.gif", max_frames=6)
    assert out["frames"] == 6
    with Image.open(tmp_path / "run.gif") as im:
        assert im.n_frames == 6 and im.size[0] > 300


def test_solve_runs_several_methods_and_plot_draws_the_saved_results(tmp_path, capsys):
    js, fig = tmp_path / "runs.json", tmp_path / "runs.png"
    code = main(["solve", str(MOTORBOAT), "--method", "ocp,apf", "--json", str(js), "--plot", str(fig)])
    assert code == 1  # the APF does not converge here
    err = capsys.readouterr().err
    assert "method" in err and "ocp" in err and "not_converged" in err  # the comparison table
    data = json.loads(js.read_text())
    assert [d["method"] for d in data] == ["ocp", "apf"] and fig.stat().st_size > 20_000
    assert data[0]["scenario_file"] == str(MOTORBOAT)
    again, gif = tmp_path / "again.png", tmp_path / "again.gif"
    assert main(["plot", str(js), "--out", str(again), "--histories", "--animate", str(gif)]) == 0
    assert again.stat().st_size > 20_000 and gif.stat().st_size > 10_000


@pytest.mark.parametrize("args, key", [
    (["solve", str(MOTORBOAT), "--method", "apf,apf"], "--method"),
    (["solve", str(MOTORBOAT), "--method", "apf,"], "--method"),
    (["solve", str(MOTORBOAT), "--animate", "run.avi"], "--animate"),
    (["solve", str(MOTORBOAT), "--histories", "h.txt"], "--histories"),
    (["plot", "nothing.json", "--out", "x.png"], "nothing.json"),
    (["plot", str(MOTORBOAT)], "--out"),
])
def test_bad_figure_options_exit_2(tmp_path, monkeypatch, capsys, args, key):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err


def test_plot_needs_a_scenario_for_a_result_from_python(tmp_path, capsys):
    r = apf_ocp.solve(apf_ocp.load_scenario(MOTORBOAT), "apf")
    r.save(tmp_path / "r.json")
    assert main(["plot", str(tmp_path / "r.json"), "--out", str(tmp_path / "r.png")]) == 2
    assert "--scenario" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "r.json"), "--out", str(tmp_path / "r.png"), "--scenario", str(MOTORBOAT)]) == 0


# ------------------------------------------------------------------ review regressions


def test_open_water_straight_crossings_get_a_square_view_and_obstacles_are_in_it():
    sc = apf_ocp.load_scenario(EXAMPLES / "local_minimum.toml")
    (x0, x1), (y0, y1), _ = fit_axes(sc, [], [])
    assert (x1 - x0) > 0.8 * (y1 - y0)
    assert x0 < sc.obstacles[0].xc < x1 and y0 < sc.obstacles[0].yc < y1


def test_a_path_beyond_a_bank_is_noted_as_clipped(sailboat_runs):
    sc, runs = sailboat_runs
    below = copy.deepcopy(runs[0])
    below.trajectory["y"] = list(np.asarray(below.trajectory["y"]) - 60.0)
    assert fit_axes(sc, [below], ["apf"])[2] == ["apf"]
    assert fit_axes(sc, runs, ["apf", "ocp"])[2] == []


def test_a_method_that_cannot_run_keeps_the_others_results(tmp_path, capsys):
    js = tmp_path / "h.json"
    code = main(["solve", str(EXAMPLES / "eddy_heading_boat.toml"), "--set", "ocp.nodes=20", "--method", "ocp,apf",
                 "--json", str(js), "--quiet"])
    assert code == 2 and "vehicle.type" in capsys.readouterr().err
    assert [d["method"] for d in json.loads(js.read_text())] == ["ocp"]


@pytest.mark.parametrize("change, key", [
    (lambda d: d["trajectory"].pop("t"), "trajectory.t"),
    (lambda d: d["trajectory"].update(x=d["trajectory"]["x"][:3]), "trajectory"),
    (lambda d: d.update(scenario_file=5), "scenario_file"),
    (lambda d: d.update(overrides="vehicle.accel_max=2"), "overrides"),
])
def test_malformed_saved_results_are_bad_input_naming_the_key(tmp_path, capsys, change, key):
    js = tmp_path / "r.json"
    assert main(["solve", str(MOTORBOAT), "--json", str(js), "--quiet"]) == 1
    d = json.loads(js.read_text())
    change(d)
    js.write_text(json.dumps(d))
    assert main(["plot", str(js), "--out", str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err


def test_plot_applies_set_on_top_of_the_recorded_overrides(tmp_path, capsys):
    js = tmp_path / "r.json"
    assert main(["solve", str(MOTORBOAT), "--json", str(js), "--quiet"]) == 1
    assert main(["plot", str(js), "--out", str(tmp_path / "r.png"), "--set", "bogus=1"]) == 2
    assert "bogus" in capsys.readouterr().err
