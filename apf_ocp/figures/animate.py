"""Animations of Results: each boat moving through the flow with its wake, the hybrid's
plan at each replanning (dashed), the OCP's plan (dotted) beside its re-simulation,
written as a GIF (pillow, which matplotlib brings) or an MP4 (where ffmpeg exists)."""
from __future__ import annotations

import os
import shutil

import numpy as np

from ..errors import ScenarioError
from ..model.model import compile_model
from .world import STYLES, clipped_note, draw_flow, draw_world, fit_axes, flow_speed_max, legend_below
from ..sim.results import atomic_file

ANIMATION_SUFFIXES = (".gif", ".mp4")
#: frames of an animation at most (a time-varying current is redrawn every frame)
MAX_FRAMES = 60


def check_animation_path(path, option="--animate") -> str:
    """The suffix of an animation file (.gif, or .mp4 with ffmpeg), or bad input."""
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise ScenarioError(f"an animation is a .gif or an .mp4, not {suffix or 'a file without suffix'}", option,
                            os.fspath(path))
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ScenarioError("an .mp4 needs ffmpeg on the PATH (none here); write a .gif instead", option,
                            os.fspath(path))
    return suffix


def _position(r, t):
    tt = np.asarray(r.trajectory["t"], float)
    return float(np.interp(t, tt, r.trajectory["x"])), float(np.interp(t, tt, r.trajectory["y"]))


def animate(scenario, results, path, labels=None, fps=10, max_frames=MAX_FRAMES, title=None) -> dict:
    """Write the animation of ``results`` over ``scenario`` to ``path``; returns
    {"path", "frames", "fps"}."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    suffix = check_animation_path(path, "path")
    results = list(results)
    if not results or any(len(r.trajectory.get("t", [])) == 0 for r in results):
        raise ScenarioError("every result to animate needs a trajectory with at least one point", "results",
                            os.fspath(path))
    labels = list(labels) if labels else [r.method for r in results]
    t_end = max((float(r.trajectory["t"][-1]) for r in results if len(r.trajectory["t"])), default=0.0)
    frames = int(max(2, min(max_frames, round(t_end * fps) + 1)))
    times = np.linspace(0.0, t_end, frames)
    fig, ax = plt.subplots(figsize=(7.5, 7.6), layout="constrained")
    xlim, ylim, clipped = fit_axes(scenario, results, labels)
    steady = getattr(compile_model(scenario), "steady", True)
    vmax = None if steady else flow_speed_max(scenario, xlim, ylim, times)
    draw_world(ax, scenario, [], labels, t=0.0, limits=(xlim, ylim), vmax=vmax)
    flow = {"artists": list(getattr(ax, "flow_artists", []))}
    boats, wakes, plans = [], [], []
    for i, (r, label) in enumerate(zip(results, labels)):
        color = STYLES[i % len(STYLES)]
        plan = r.extra.get("plan")
        if isinstance(plan, dict) and "x" in plan:  # the OCP: its plan, beside the re-simulated run
            ax.plot(plan["x"], plan["y"], ":", color=color, lw=1.2, zorder=4, label=f"{label}: plan")
            resim = r.extra.get("resimulated")
            rx = resim.get("x", []) if isinstance(resim, dict) else []
            if len(rx) and (len(rx) != len(plan["x"]) or not np.allclose(rx, plan["x"])):
                ax.plot(resim["x"], resim["y"], "-.", color=color, lw=1.0, zorder=4,
                        label=f"{label}: plan re-simulated on the plant")
        wakes.append(ax.plot([], [], "-", color=color, lw=1.6, zorder=5,
                             label=f"{label}: {r.status}, t_f = {r.t_f:.2f} s")[0])
        boats.append(ax.plot([], [], "o", color=color, mec="k", ms=8, zorder=8)[0])
        replans = r.extra.get("plans") if isinstance(r.extra.get("plans"), list) else []
        plans.append((replans, ax.plot([], [], "--", color=color, lw=1.2, zorder=6,
                                       label=f"{label}: plan at each replanning" if replans else None)[0]))
    legend_below(ax, fontsize=7, fig_level=True)
    head = ax.set_title(f"{title or scenario.name}: t = {t_end:.2f} s{clipped_note(clipped)}")
    fig.canvas.draw()
    fig.set_layout_engine("none")  # lay out once: every frame has the same parts

    def frame(k):
        t = times[k]
        if not steady:  # the current changes in time: replace it by this frame's
            for artist in flow["artists"]:
                artist.remove()
            flow["artists"] = draw_flow(ax, scenario, xlim, ylim, t, colorbar=False, vmax=vmax)
        for r, boat, wake, (replans, line) in zip(results, boats, wakes, plans):
            tt = np.asarray(r.trajectory["t"], float)
            upto = tt <= t
            wake.set_data(np.asarray(r.trajectory["x"])[upto], np.asarray(r.trajectory["y"])[upto])
            boat.set_data([_position(r, min(t, tt[-1]))[0]], [_position(r, min(t, tt[-1]))[1]])
            current = [p for p in replans if p["t"] <= t]
            if current:
                line.set_data(current[-1]["x"], current[-1]["y"])
        head.set_text(f"{title or scenario.name}: t = {t:.2f} s{clipped_note(clipped)}")
        return boats + wakes + [p[1] for p in plans] + [head]

    anim = animation.FuncAnimation(fig, frame, frames=frames, blit=steady)  # blit: the background drawn once
    writer = animation.PillowWriter(fps=fps) if suffix == ".gif" else animation.FFMpegWriter(fps=fps)
    try:
        with atomic_file(path) as tmp:  # never half a file, on Ctrl-C or an error
            anim.save(tmp, writer=writer, dpi=80)
    finally:
        plt.close(fig)
    return {"path": os.fspath(path), "frames": frames, "fps": fps}
