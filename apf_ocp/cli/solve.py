"""``apf-ocp solve`` (one method or several, compared and overlaid) and ``apf-ocp plot``
(saved results drawn again: trajectories, time histories, animations)."""
from __future__ import annotations

import json
import math
import os

from .support import PLOT_SUFFIXES, check_output_path, log, progress, same_file
from ..errors import ScenarioError

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def split_methods(text: str) -> list:
    """``"apf,ocp"`` -> ["apf", "ocp"], each a known method, none twice."""
    from ..api import check_method
    names = [m.strip() for m in str(text).split(",")]
    if not all(names):
        raise ScenarioError(f"expected METHOD or METHOD,METHOD,...; got {text!r}", "--method", "apf-ocp")
    methods = [check_method(m, key="--method", source="apf-ocp") for m in names]
    if len(set(methods)) != len(methods):
        raise ScenarioError(f"a method is named twice in {text!r}", "--method", "apf-ocp")
    return methods


def _check_figure_outputs(outputs, inputs) -> None:
    """Every output path writable, of the right kind, none the same as another or an input."""
    from ..figures.animate import check_animation_path
    named = [(o, p) for o, p in outputs if p]
    for option, path in named:
        check_output_path(path, option)
        if option in ("--plot", "--out", "--histories") and not path.lower().endswith(PLOT_SUFFIXES):
            raise ScenarioError("a figure file must end in .png, .pdf or .svg", option, path)
        if option == "--animate":
            check_animation_path(path)
    for i, (option, path) in enumerate(named):
        for other, earlier in named[:i]:
            if same_file(path, earlier):
                raise ScenarioError(f"names the same file as {other}", option, path)
        for source, what in inputs:
            if os.path.exists(source) and same_file(path, source):
                raise ScenarioError(f"is {what}; writing it would destroy it", option, path)


def _num(value) -> str:
    return f"{value:.3f}" if isinstance(value, (int, float)) and math.isfinite(value) else "n/a"


def comparison_table(results) -> str:
    rows = [("method", "status", "t_f [s]", "x-dist [m]", "speed [m/s]", "compute [s]")]
    for r in results:
        rows.append((r.method, r.status, _num(r.t_f), _num(r.x_distance_from_goal), _num(r.final_speed),
                     _num(r.compute.total_s)))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows)


def draw(scenario, results, args, title) -> None:
    """--plot, --histories and --animate, from the same Results."""
    from ..figures.plots import plot_overview, plot_time_histories, plot_trajectories
    from ..sim.results import atomic_file  # each figure complete or absent, Ctrl-C or not
    if getattr(args, "out", None):  # apf-ocp plot: one figure, with the histories beside it when asked
        with atomic_file(args.out) as tmp:
            (plot_overview if args.histories else plot_trajectories)(scenario, results, tmp, title=title)
    if getattr(args, "plot", None):
        with atomic_file(args.plot) as tmp:
            plot_trajectories(scenario, results, tmp, title=title)
    if isinstance(getattr(args, "histories", None), str):
        with atomic_file(args.histories) as tmp:
            plot_time_histories(results, tmp, title=title, scenario=scenario)
    if getattr(args, "animate", None):
        from ..figures.animate import animate
        out = animate(scenario, results, args.animate, title=title)
        log(f"wrote {out['path']} ({out['frames']} frames at {out['fps']} fps)")


def cmd_solve(args) -> int:
    from ..api import solve
    from ..sim.results import write_text_atomic
    from ..scenario.scenario_file import load_scenario

    methods = split_methods(args.method)
    _check_figure_outputs([("--json", args.json), ("--plot", args.plot), ("--histories", args.histories),
                           ("--animate", args.animate)], [(args.scenario, "the scenario file")])
    scenario = load_scenario(args.scenario, args.overrides)
    results, errors = [], []
    for method in methods:
        if method == "ocp" and not args.quiet:
            log(f"building the OCP NLP ({scenario.ocp.nodes} nodes)...")
        try:
            r = solve(scenario, method, progress=progress(args.quiet))
        except ScenarioError as err:  # this method cannot run here: the others' results are kept
            if len(methods) == 1:
                raise
            errors.append(err)
            continue
        r.extra["scenario_file"] = os.path.abspath(args.scenario)  # so apf-ocp plot can draw it again
        r.extra["overrides"] = list(args.overrides)
        results.append(r)
        if r.status == "interrupted":
            break
    if not results:
        raise errors[0]
    # one method: its Result's JSON object, as always; several: a JSON array of them
    text = results[0].to_json() if len(methods) == 1 else json.dumps([r.to_dict() for r in results], indent=1,
                                                                      allow_nan=False)
    if args.json:
        write_text_atomic(args.json, text + "\n")
    else:
        print(text)
    if results[-1].status == "interrupted":  # Ctrl-C in a closed loop: the trajectory so far is saved
        saved = f"; the trajectory so far is in {args.json}" if args.json else ""
        log(f"{results[-1].message or 'interrupted'}{saved}")
        return EXIT_INTERRUPTED
    draw(scenario, results, args, title=f"{scenario.name}: {', '.join(r.method for r in results)}")
    if not args.quiet:
        if len(results) > 1:
            log(comparison_table(results))
        for r in results:
            log(r.summary())
    for err in errors:  # bad input for some methods: said last, exit 2, the others' results written
        log(f"error: {err}")
    if errors:
        return EXIT_BAD_INPUT
    return EXIT_OK if all(r.converged for r in results) else EXIT_NOT_CONVERGED


def load_results(paths) -> list:
    """Results from files that hold one Result's JSON object or an array of them."""
    from ..sim.results import Result
    out = []
    for path in paths:
        try:
            with open(path, "rb") as fh:
                data = json.loads(fh.read())
        except FileNotFoundError:
            raise ScenarioError("no such file", source=path) from None
        except IsADirectoryError:
            raise ScenarioError("is a directory, not a result file", source=path) from None
        except (json.JSONDecodeError, UnicodeDecodeError, ValueError) as exc:
            raise ScenarioError(f"not a result JSON: {type(exc).__name__}", source=path) from None
        except OSError as exc:
            raise ScenarioError(f"cannot read it: {exc.strerror or exc}", source=path) from None
        items = data if isinstance(data, list) else [data]
        if not items:
            raise ScenarioError("an empty list: no result to draw", source=path)
        for i, d in enumerate(items):
            where = f"{path}[{i}]" if isinstance(data, list) else path
            r = Result.from_dict(d, source=where)
            check_drawable(r, where)
            out.append(r)
    return out


def check_drawable(r, where) -> None:
    """What a figure reads from a Result: its trajectory's t, x, y (numbers or null, one
    length, at least one point), and the scenario file and overrides it names."""
    traj = r.trajectory
    for key in ("t", "x", "y"):
        values = traj.get(key)
        if not isinstance(values, list) or not all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
                                                   for v in values):
            raise ScenarioError("expected a list of numbers", f"trajectory.{key}", where)
    if not traj["t"] or not (len(traj["t"]) == len(traj["x"]) == len(traj["y"])):
        raise ScenarioError(f"t, x and y need one length of at least 1, got {len(traj['t'])}, {len(traj['x'])}, "
                            f"{len(traj['y'])}", "trajectory", where)
    if not isinstance(r.extra.get("scenario_file", ""), (str, type(None))):
        raise ScenarioError("expected a file path", "scenario_file", where)
    overrides = r.extra.get("overrides", [])
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise ScenarioError("expected a list of KEY=VALUE strings", "overrides", where)


def cmd_plot(args) -> int:
    from ..scenario.scenario_file import load_scenario

    if not (args.out or args.animate):
        raise ScenarioError("nothing to write: give --out FIG.png and/or --animate OUT.gif", "--out", "apf-ocp")
    _check_figure_outputs([("--out", args.out), ("--animate", args.animate)],
                          [(p, "a result file") for p in args.results] + [(args.scenario or "", "the scenario file")])
    results = load_results(args.results)
    if args.scenario:
        scenario = load_scenario(args.scenario, args.overrides)
    else:
        sources = {(r.extra.get("scenario_file"), tuple(r.extra.get("overrides") or ())) for r in results}
        if len(sources) > 1:
            raise ScenarioError("the results come from different scenarios (or overrides); pass --scenario FILE",
                                "--scenario", "apf-ocp")
        (path, overrides), = sources
        if not path:
            raise ScenarioError("the result does not name its scenario file (it was not solved from the CLI); "
                                "pass --scenario FILE", "--scenario", args.results[0])
        scenario = load_scenario(path, list(overrides) + list(args.overrides))  # --set on top of the recorded
    draw(scenario, results, args, title=f"{scenario.name}: {', '.join(r.method for r in results)}")
    for path in (args.out, args.animate):
        if path:
            print(path)
    return EXIT_OK
