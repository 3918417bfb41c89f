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
import time

from .solve import cmd_plot, cmd_solve
from .support import check_output_folder, check_output_path, log, probe, progress

_progress = progress  # its old name (tests, scripts)
from ..errors import CtrlC, ScenarioError, caused_by_interrupt, still_building

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: same form and code as ours
        self.print_usage(sys.stderr)
        raise ScenarioError(message, source="apf-ocp")


def _parser() -> argparse.ArgumentParser:
    from ..version import __version__
    from ..api import METHODS

    methods = ", ".join(METHODS)
    p = _Parser(prog="apf-ocp", description="APF guidance and optimal control in flow fields",
                epilog=f"methods (apf-ocp solve --method): {methods}. Exit codes: 0 converged, 1 not "
                       "converged, 2 bad input, 130 interrupted.")
    p.add_argument("--version", action="version", version=f"apf-ocp {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("solve", help=f"run one method or several ({methods}) on a scenario file",
                       epilog=f"methods: {methods}. Several (--method apf,ocp): one table, one figure, and --json "
                              "holds a JSON array of their results.")
    s.add_argument("scenario", help="scenario TOML file")
    s.add_argument("--method", default="apf", metavar="METHOD[,METHOD...]",
                   help=f"guidance method(s), comma-separated, from {methods} (default: apf)")
    s.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted, e.g. stream.u_max=2); repeatable")
    s.add_argument("--json", metavar="OUT", help="write the result JSON here (default: print it)")
    s.add_argument("--plot", metavar="OUT.png", help="draw the paths over the current, features and potential")
    s.add_argument("--histories", metavar="OUT.png", help="draw the speed, controls and thrust against time")
    s.add_argument("--animate", metavar="OUT.gif", help="animate the run(s) (.gif; .mp4 where ffmpeg exists)")
    s.add_argument("--quiet", action="store_true", help="no progress or summary on stderr")
    pl = sub.add_parser("plot", help="draw saved results again (apf-ocp solve --json files)")
    pl.add_argument("results", nargs="+", metavar="RESULT.json", help="result JSON files (an object or an array)")
    pl.add_argument("--out", metavar="FIG.png", help="the figure (.png, .pdf or .svg)")
    pl.add_argument("--histories", action="store_true", help="add the speed, controls and thrust against time")
    pl.add_argument("--animate", metavar="OUT.gif", help="animate the run(s) (.gif; .mp4 where ffmpeg exists)")
    pl.add_argument("--scenario", metavar="FILE", help="the scenario (default: the file the results name)")
    pl.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="overrides of --scenario")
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
    c.add_argument("--solver", default=None, help="RH / OCP solver: fatrop or sqpmethod (default: the scenario's "
                                                  "hybrid.solver / ocp.solver; fatrop where it says ipopt)")
    c.add_argument("--qpsol", default=None, help="sqpmethod's QP solver: qrqp (libc and libm only), daqp, osqp "
                                                 "(default: the scenario's hybrid.qpsol; qrqp for the OCP)")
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


# ---------------------------------------------------------------- commands


def cmd_reproduce(args) -> int:
    from ..report.report import reproduce

    check_output_folder(args.out, "--out")
    path = reproduce(args.out, quick=args.quick, log=log)
    print(path)
    return EXIT_OK


def cmd_bench(args) -> int:
    import json
    from ..benchmark import EXIT_SLOWER, default_spec_path, load_spec, run_spec
    from ..sim.results import write_text_atomic
    if args.json:
        check_output_path(args.json, "--json")
    check_output_folder(args.out, "--out")
    for option, value in (("--noise", args.noise), ("--min-change", args.min_change)):
        if value is not None and not (value >= 0 and value < float("inf")):
            raise ScenarioError(f"must be a number >= 0, not {value}", option, "apf-ocp")
    spec = load_spec(args.spec or default_spec_path())
    if args.baseline:
        from ..benchmark.baseline import load_baseline
        load_baseline(args.baseline)  # bad input before any work
    run = run_spec(spec, args.out, quick=args.quick, baseline=args.baseline, noise=args.noise,
                   min_change_s=args.min_change, log=log)
    if args.json:
        from ..benchmark.output import clean_run
        write_text_atomic(args.json, json.dumps(clean_run(run), indent=1, default=str) + "\n")
    print(os.path.join(args.out, "report.md"))
    if run.get("interrupted"):
        return interrupted()
    b = run.get("baseline", {})
    if b.get("slower") or b.get("changed"):
        log(f"against {args.baseline}: {b['slower']} record(s) slower beyond the noise threshold, "
             f"{b['changed']} with a changed t_f or status")
        return EXIT_SLOWER
    return EXIT_OK


def cmd_sweep(args) -> int:
    from ..sweep import load_study, run_sweep

    check_output_folder(args.out, "--out")
    study = load_study(args.study, quick=args.quick)
    s = run_sweep(study, args.out, executor=args.executor, scheduler=args.scheduler, workers=args.workers,
                  retry_failed=args.retry_failed, keep_results=args.save_results, quiet=args.quiet,
                  log=None if args.quiet else log)
    if not args.quiet:
        log(f"ran {s['ran']} case(s) in {s['wall_s']:.1f} s ({s['throughput']:.2f}/s), skipped {s['skipped']}, "
             f"{s['errors']} error(s); {s['recorded']} of {s['cases']} recorded")
        for method, statuses in sorted(s["by_method"].items()):
            log(f"  {method}: " + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items())))
    print(os.path.join(args.out, "results.jsonl"))
    if s.get("interrupted"):
        return interrupted()
    return EXIT_OK if s["recorded"] == s["cases"] else EXIT_NOT_CONVERGED


def cmd_sweep_report(args) -> int:
    from ..sweep import sweep_report

    if not os.path.isdir(args.dir):
        raise ScenarioError("is not a folder", "DIR", args.dir)
    probe(args.dir, "DIR", args.dir)
    for path in sweep_report(args.dir, log=log).values():
        print(path)
    return EXIT_OK


def cmd_codegen(args) -> int:
    import json
    from .. import codegen
    from ..scenario.scenario_file import load_scenario

    if args.method not in codegen.METHODS:
        raise ScenarioError(f"unknown method {args.method!r} for code generation; available: "
                            f"{', '.join(codegen.METHODS)}", "--method", "apf-ocp")
    check_output_folder(args.out, "--out")
    scenario = load_scenario(args.scenario, args.overrides)
    settings = codegen.CodegenSettings(name=args.name, solver=args.solver, qpsol=args.qpsol, cc=args.cc,
                                       cflags=tuple((args.cflags or "").split()))
    manifest = codegen.generate(scenario, args.method, args.out, settings)
    size = sum(manifest.files.values())
    log(f"{'reused the export in' if manifest.reused else 'generated'} {args.out} ({manifest.name}, "
         f"{len(manifest.files)} files, {size / 1e3:.0f} kB of C; hash {manifest.hash[:12]})")
    if args.build or args.run:
        tic = time.perf_counter()
        binary = codegen.build(manifest, cc=args.cc, cflags=args.cflags)
        log(f"built {binary} in {time.perf_counter() - tic:.1f} s")
    if args.run:
        out = codegen.run_harness(manifest)
        print(json.dumps(out, indent=1))
        return EXIT_OK if out.get("status") == "converged" else EXIT_NOT_CONVERGED
    print(manifest.out_dir / "manifest.json")
    return EXIT_OK


def interrupted(ending: bool = False) -> int:
    """Ctrl-C: say so; exit 130.  ``ending`` (the process ends with the command) or
    under an NLP build still running in a thread (``errors.interruptible``), the
    process ends here, at once (``os._exit``): called where the KeyboardInterrupt is
    caught, before its traceback frees the frames, this skips the teardown of a large
    NLP's CasADi graphs (a second or more at 1000 nodes), and the interpreter's own
    exit, which would abort under the thread."""
    print("interrupted", file=sys.stderr, flush=True)
    if ending or still_building():
        sys.stdout.flush()
        os._exit(EXIT_INTERRUPTED)
    return EXIT_INTERRUPTED


def main(argv=None) -> int:
    """The command line; ``argv`` None: the process's own arguments, and the process ends
    with it (interrupted, at once: :func:`interrupted`)."""
    code = run(argv, ending=argv is None)
    if code == EXIT_INTERRUPTED and (argv is None or still_building()):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _unraisable(hook):
    """``sys.unraisablehook`` that keeps quiet about a KeyboardInterrupt raised inside a
    ``__del__`` or a weakref callback (Python prints those with a traceback)."""
    def quiet(info):
        if not isinstance(info.exc_value, KeyboardInterrupt):
            hook(info)
    return quiet


def run(argv=None, ending: bool = False) -> int:
    """The command named in ``argv``; its exit code (``ending``: see :func:`interrupted`).  While it runs, Ctrl-C raises
    KeyboardInterrupt, and again each second until the command has stopped: a press that
    a C++ call or a ``__del__`` swallowed is not lost."""
    hook, sys.unraisablehook = sys.unraisablehook, _unraisable(sys.unraisablehook)
    stop = CtrlC(stop=True, again_s=1.0)
    try:
        args = _parser().parse_args(argv)
        commands = {"solve": cmd_solve, "plot": cmd_plot, "reproduce": cmd_reproduce, "bench": cmd_bench, "codegen": cmd_codegen,
                    "sweep": cmd_sweep, "sweep-report": cmd_sweep_report}
        code = commands[args.command](args)
        stop.restore()
        return interrupted() if stop.pressed and code != EXIT_INTERRUPTED else code
    except SystemExit as done:  # --help, --version
        return done.code if isinstance(done.code, int) else EXIT_OK
    except ScenarioError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return interrupted(ending)
    except Exception as exc:  # a failure inside a solver or a bug: say so, briefly
        if caused_by_interrupt(exc):  # Ctrl-C inside a CasADi call can surface as a SystemError
            return interrupted(ending)
        if os.environ.get("APF_OCP_DEBUG"):
            raise
        print(f"failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} "
              "(set APF_OCP_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    finally:
        stop.restore()
        sys.unraisablehook = hook


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
