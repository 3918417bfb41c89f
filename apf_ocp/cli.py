"""``apf-ocp``: the command line, a thin layer over the public Python functions.

Exit codes: 0 done and converged; 1 ran but did not converge (the JSON says
why); 2 bad input (``error: SOURCE: KEY: problem``, no traceback, nothing
written); 130 interrupted (Ctrl-C; a closed-loop run still saves what it has).
Every output path is checked before any work starts.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

from .errors import ScenarioError, caused_by_interrupt

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: same form and code as ours
        self.print_usage(sys.stderr)
        raise ScenarioError(message, source="apf-ocp")


def _parser() -> argparse.ArgumentParser:
    from .version import __version__
    from .api import METHODS

    methods = ", ".join(METHODS)
    p = _Parser(prog="apf-ocp", description="APF guidance and optimal control in flow fields",
                epilog=f"methods (apf-ocp solve --method): {methods}. Exit codes: 0 converged, 1 not "
                       "converged, 2 bad input, 130 interrupted.")
    p.add_argument("--version", action="version", version=f"apf-ocp {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("solve", help=f"run one method ({methods}) on a scenario file",
                       epilog=f"methods: {methods}")
    s.add_argument("scenario", help="scenario TOML file")
    s.add_argument("--method", default="apf", metavar="METHOD",
                   help=f"guidance method, one of {methods} (default: apf)")
    s.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted, e.g. stream.u_max=2); repeatable")
    s.add_argument("--json", metavar="OUT", help="write the result JSON here (default: print it)")
    s.add_argument("--plot", metavar="OUT.png", help="draw the trajectory over current and potential contours")
    s.add_argument("--quiet", action="store_true", help="no progress or summary on stderr")
    b = sub.add_parser("bench", help="benchmark cases x methods x variants from a spec (medians, build apart)",
                       epilog="docs/benchmarks.md: the spec, the records, the baseline. Exit 3: slower than "
                              "--baseline beyond the noise threshold.")
    b.add_argument("spec", nargs="?", default=None, help="spec TOML (default: benchmarks/thesis.toml)")
    b.add_argument("--out", default="bench", metavar="DIR", help="output folder (default: bench)")
    b.add_argument("--baseline", metavar="OLD.json", help="compare with an earlier results.json; exit 3 if slower")
    b.add_argument("--noise", type=float, default=None, help="relative threshold for --baseline (spec's, or 0.25)")
    b.add_argument("--min-change", type=float, default=None, metavar="SECONDS",
                   help="absolute threshold for --baseline (spec's, or 0.002 s)")
    b.add_argument("--quick", action="store_true", help="the spec's [quick] variant: fewer repeats and records")
    b.add_argument("--json", metavar="OUT", help="also write results.json here")
    c = sub.add_parser("codegen", help="export a method as C (law, harness, Makefile); --build compiles it",
                       epilog="docs/codegen.md: the C API, cross-compiling, sizes and times")
    c.add_argument("scenario", help="scenario TOML file")
    c.add_argument("--method", required=True, metavar="METHOD", help="apf, continuous, hybrid or ocp")
    c.add_argument("--out", required=True, metavar="DIR", help="folder for the generated C")
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted); repeatable")
    c.add_argument("--solver", default="fatrop", help="RH / OCP solver: fatrop (default) or sqpmethod")
    c.add_argument("--qpsol", default="qrqp", help="sqpmethod's QP solver: qrqp (libc and libm only), daqp, osqp")
    c.add_argument("--name", default="", help="prefix of every C symbol and file (default apf_ocp_METHOD)")
    c.add_argument("--build", action="store_true", help="compile DIR/bin/closed_loop and DIR/lib/libNAME.so")
    c.add_argument("--run", action="store_true", help="build and run the harness; print its JSON")
    c.add_argument("--cc", default="cc", help="C compiler (default cc)")
    c.add_argument("--cflags", default=None, help='compiler flags (default "-O2"; -O1 for very large files)')
    w = sub.add_parser("sweep", help="a study's cases (grid x random draws x methods) on Dask, resumable",
                       epilog="docs/sweeps.md: the study file, executors, resume and kill -9, results.jsonl")
    w.add_argument("study", help="study TOML file")
    w.add_argument("--out", required=True, metavar="DIR", help="results folder (the same DIR resumes)")
    w.add_argument("--executor", default="local", help="local (a Dask LocalCluster, default), dask (--scheduler) "
                                                        "or serial (this process, no Dask)")
    w.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler (--executor dask)")
    w.add_argument("--workers", type=int, default=None, metavar="N", help="local worker processes (default: cores)")
    w.add_argument("--retry-failed", action="store_true", help="rerun the cases recorded with an error")
    w.add_argument("--save-results", action="store_true", help="also keep each case's Result JSON in DIR/results/")
    w.add_argument("--quick", action="store_true", help="the study's [quick] variant")
    w.add_argument("--quiet", action="store_true", help="no progress bar or summary on stderr")
    sr = sub.add_parser("sweep-report", help="a sweep's summary.md, figures and results.parquet")
    sr.add_argument("dir", metavar="DIR", help="the folder of apf-ocp sweep --out")
    r = sub.add_parser("reproduce", help="every thesis table beside ours, in DIR/report.md")
    r.add_argument("--out", default="out", metavar="DIR", help="output folder (default: out)")
    r.add_argument("--quick", action="store_true", help="the fast variant (CI): fewer repeats and cases")
    return p


# ---------------------------------------------------------------- output paths, checked before any work


def _probe(folder: str, option: str, path: str) -> None:
    """Create and remove a temporary file in ``folder``: the one honest test that
    it is writable (``os.access`` says yes to root, and to folders such as /proc)."""
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".apf-ocp-probe-")
    except OSError as exc:
        raise ScenarioError(f"cannot write in folder {folder}: {exc.strerror or exc}", option, path) from None
    os.close(fd)
    os.unlink(tmp)


def _check_output_path(path: str, option: str) -> None:
    """A file the run will write (atomically: a temporary file renamed over it)."""
    if os.path.isdir(path):
        raise ScenarioError("is a directory", option, path)
    if os.path.exists(path) and not os.path.isfile(path):
        raise ScenarioError("exists and is not a regular file", option, path)
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(folder):
        raise ScenarioError(f"folder {folder} does not exist", option, path)
    _probe(folder, option, path)


def _check_output_folder(path: str, option: str) -> None:
    """A folder the run will create if needed and write into."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise ScenarioError("exists and is not a folder", option, path)
    if os.path.isdir(path):
        _probe(path, option, path)
        return
    parent = os.path.dirname(os.path.abspath(path))
    while parent and not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise ScenarioError(f"{parent} is not a folder", option, path)
    try:  # the folder would be created below parent: try that
        os.rmdir(tempfile.mkdtemp(dir=parent, prefix=".apf-ocp-probe-"))
    except OSError as exc:
        raise ScenarioError(f"cannot create a folder in {parent}: {exc.strerror or exc}", option, path) from None


def _same_file(a: str, b: str) -> bool:
    if os.path.exists(a) and os.path.exists(b):
        return os.path.samefile(a, b)
    return os.path.normcase(os.path.realpath(a)) == os.path.normcase(os.path.realpath(b))


def _check_solve_outputs(args) -> None:
    if args.json:
        _check_output_path(args.json, "--json")
    if args.plot:
        _check_output_path(args.plot, "--plot")
        if args.json and _same_file(args.json, args.plot):
            raise ScenarioError("names the same file as --json; the plot would overwrite the result JSON",
                                "--plot", args.plot)
        if not args.plot.lower().endswith(PLOT_SUFFIXES):
            raise ScenarioError("the plot file must end in .png, .pdf or .svg", "--plot", args.plot)
    for option, path in (("--json", args.json), ("--plot", args.plot)):
        if path and os.path.exists(args.scenario) and _same_file(path, args.scenario):
            raise ScenarioError("is the scenario file; writing it would destroy the scenario", option, path)


# ---------------------------------------------------------------- progress


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


def _progress(quiet, clock=time.monotonic, interval=1.0):
    """The closed loop's progress callback ``(t, t_max)``: at most one line per
    ``interval`` seconds of wall time, with an ETA from the elapsed wall time and
    t / t_max (an upper bound: a run usually ends before t_max)."""
    if quiet:
        return None
    state = {}

    def show(t, t_max):
        now = clock()
        if not state:  # the first call (t = 0): start the clock
            state.update(start=now, last=now, t0=t)
            return
        if now - state["last"] < interval:
            return
        state["last"] = now
        elapsed, done = now - state["start"], t - state["t0"]
        line = f"  ... t = {t:.1f} s of at most {t_max:g} s, {_duration(elapsed)} elapsed"
        if done > 0 and t_max > t:
            line += f", at most ~{_duration(elapsed * (t_max - t) / done)} to go"
        _log(line)
    return show


# ---------------------------------------------------------------- commands


def cmd_solve(args) -> int:
    from .api import check_method, solve
    from .scenario_file import load_scenario

    check_method(args.method, key="--method", source="apf-ocp")
    _check_solve_outputs(args)
    scenario = load_scenario(args.scenario, args.overrides)
    if args.method == "ocp" and not args.quiet:
        _log(f"building the OCP NLP ({scenario.ocp.nodes} nodes)...")
    result = solve(scenario, args.method, progress=_progress(args.quiet))
    if args.json:
        result.save(args.json)
    else:
        print(result.to_json())
    if result.status == "interrupted":  # Ctrl-C in a closed loop: the trajectory so far is saved
        saved = f"; the trajectory so far is in {args.json}" if args.json else ""
        _log(f"{result.message or 'interrupted'}{saved}")
        return EXIT_INTERRUPTED
    if args.plot:
        from .plots import plot_trajectories
        plot_trajectories(scenario, [result], args.plot, title=f"{scenario.name}: {args.method}")
    if not args.quiet:
        _log(result.summary())
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def cmd_reproduce(args) -> int:
    from .report import reproduce

    _check_output_folder(args.out, "--out")
    path = reproduce(args.out, quick=args.quick, log=_log)
    print(path)
    return EXIT_OK


def cmd_bench(args) -> int:
    import json
    from .benchmark import EXIT_SLOWER, default_spec_path, load_spec, run_spec
    from .results import write_text_atomic
    if args.json:
        _check_output_path(args.json, "--json")
    _check_output_folder(args.out, "--out")
    for option, value in (("--noise", args.noise), ("--min-change", args.min_change)):
        if value is not None and not (value >= 0 and value < float("inf")):
            raise ScenarioError(f"must be a number >= 0, not {value}", option, "apf-ocp")
    spec = load_spec(args.spec or default_spec_path())
    if args.baseline:
        from .benchmark.baseline import load_baseline
        load_baseline(args.baseline)  # bad input before any work
    run = run_spec(spec, args.out, quick=args.quick, baseline=args.baseline, noise=args.noise,
                   min_change_s=args.min_change, log=_log)
    if args.json:
        from .benchmark.output import clean_run
        write_text_atomic(args.json, json.dumps(clean_run(run), indent=1, default=str) + "\n")
    print(os.path.join(args.out, "report.md"))
    if run.get("interrupted"):
        return EXIT_INTERRUPTED
    b = run.get("baseline", {})
    if b.get("slower") or b.get("changed"):
        _log(f"against {args.baseline}: {b['slower']} record(s) slower beyond the noise threshold, "
             f"{b['changed']} with a changed t_f or status")
        return EXIT_SLOWER
    return EXIT_OK


def cmd_sweep(args) -> int:
    from .sweep import load_study, run_sweep

    _check_output_folder(args.out, "--out")
    study = load_study(args.study, quick=args.quick)
    s = run_sweep(study, args.out, executor=args.executor, scheduler=args.scheduler, workers=args.workers,
                  retry_failed=args.retry_failed, keep_results=args.save_results, quiet=args.quiet,
                  log=None if args.quiet else _log)
    if not args.quiet:
        _log(f"ran {s['ran']} case(s) in {s['wall_s']:.1f} s ({s['throughput']:.2f}/s), skipped {s['skipped']}, "
             f"{s['errors']} error(s); {s['recorded']} of {s['cases']} recorded")
        for method, statuses in sorted(s["by_method"].items()):
            _log(f"  {method}: " + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items())))
    print(os.path.join(args.out, "results.jsonl"))
    if s.get("interrupted"):
        return EXIT_INTERRUPTED
    return EXIT_OK if s["recorded"] == s["cases"] else EXIT_NOT_CONVERGED


def cmd_sweep_report(args) -> int:
    from .sweep import sweep_report

    if not os.path.isdir(args.dir):
        raise ScenarioError("is not a folder", "DIR", args.dir)
    _probe(args.dir, "DIR", args.dir)
    for path in sweep_report(args.dir, log=_log).values():
        print(path)
    return EXIT_OK


def cmd_codegen(args) -> int:
    import json
    from . import codegen
    from .scenario_file import load_scenario

    if args.method not in codegen.METHODS:
        raise ScenarioError(f"unknown method {args.method!r} for code generation; available: "
                            f"{', '.join(codegen.METHODS)}", "--method", "apf-ocp")
    _check_output_folder(args.out, "--out")
    scenario = load_scenario(args.scenario, args.overrides)
    settings = codegen.CodegenSettings(name=args.name, solver=args.solver, qpsol=args.qpsol, cc=args.cc,
                                       cflags=tuple((args.cflags or "").split()))
    manifest = codegen.generate(scenario, args.method, args.out, settings)
    size = sum(manifest.files.values())
    _log(f"{'reused the export in' if manifest.reused else 'generated'} {args.out} ({manifest.name}, "
         f"{len(manifest.files)} files, {size / 1e3:.0f} kB of C; hash {manifest.hash[:12]})")
    if args.build or args.run:
        tic = time.perf_counter()
        binary = codegen.build(manifest, cc=args.cc, cflags=args.cflags)
        _log(f"built {binary} in {time.perf_counter() - tic:.1f} s")
    if args.run:
        out = codegen.run_harness(manifest)
        print(json.dumps(out, indent=1))
        return EXIT_OK if out.get("status") == "converged" else EXIT_NOT_CONVERGED
    print(manifest.out_dir / "manifest.json")
    return EXIT_OK


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        commands = {"solve": cmd_solve, "reproduce": cmd_reproduce, "bench": cmd_bench, "codegen": cmd_codegen,
                    "sweep": cmd_sweep, "sweep-report": cmd_sweep_report}
        return commands[args.command](args)
    except SystemExit as stop:  # --help, --version
        return stop.code if isinstance(stop.code, int) else EXIT_OK
    except ScenarioError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # a failure inside a solver or a bug: say so, briefly
        if caused_by_interrupt(exc):  # Ctrl-C inside a CasADi call can surface as a SystemError
            print("interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        if os.environ.get("APF_OCP_DEBUG"):
            raise
        print(f"failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} "
              "(set APF_OCP_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_NOT_CONVERGED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
