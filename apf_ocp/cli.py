"""``apf-ocp``: the command line, a thin layer over the public Python functions.

Exit codes: 0 done and converged; 1 ran but did not converge (the JSON says
why); 2 bad input (``error: FILE: KEY: problem``, no traceback).
"""
from __future__ import annotations

import argparse
import os
import sys

from .errors import ScenarioError

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: same form and code as ours
        self.print_usage(sys.stderr)
        raise ScenarioError(message, source="apf-ocp")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="apf-ocp", description="APF guidance and optimal control in flow fields")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("solve", help="run one method on a scenario file")
    s.add_argument("scenario", help="scenario TOML file")
    s.add_argument("--method", default="apf", help="guidance method (default: apf)")
    s.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted, e.g. stream.u_max=2); repeatable")
    s.add_argument("--json", metavar="OUT", help="write the result JSON here (default: print it)")
    s.add_argument("--plot", metavar="OUT.png", help="draw the trajectory over current and potential contours")
    s.add_argument("--quiet", action="store_true", help="no progress or summary on stderr")
    b = sub.add_parser("bench", help="time the OCP and the APF on the thesis cases (medians, build apart)")
    b.add_argument("--quick", action="store_true", help="fewer repeats, no scaling study")
    b.add_argument("--json", metavar="OUT", help="write the timings as JSON here")
    r = sub.add_parser("reproduce", help="every thesis table beside ours, in DIR/report.md")
    r.add_argument("--out", default="out", metavar="DIR", help="output folder (default: out)")
    r.add_argument("--quick", action="store_true", help="the fast variant (CI): fewer repeats and cases")
    return p


def _check_output_path(path: str, option: str) -> None:
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if os.path.isdir(path):
        raise ScenarioError("is a directory", option, path)
    if not os.path.isdir(folder):
        raise ScenarioError(f"folder {folder} does not exist", option, path)
    if not os.access(folder, os.W_OK):
        raise ScenarioError(f"folder {folder} is not writable", option, path)


def _progress(quiet):
    if quiet:
        return None

    def show(t, t_max):
        print(f"  ... t = {t:.1f} s of at most {t_max:g} s", file=sys.stderr, flush=True)
    return show


def cmd_solve(args) -> int:
    from .api import check_method, solve
    from .scenario_file import load_scenario

    check_method(args.method)
    if args.json:
        _check_output_path(args.json, "--json")
    if args.plot:
        _check_output_path(args.plot, "--plot")
        if not args.plot.lower().endswith((".png", ".pdf", ".svg")):
            raise ScenarioError("the plot file must end in .png, .pdf or .svg", "--plot", args.plot)
    scenario = load_scenario(args.scenario, args.overrides)
    result = solve(scenario, args.method, progress=_progress(args.quiet))
    if args.json:
        result.save(args.json)
    else:
        print(result.to_json())
    if args.plot:
        from .plots import plot_trajectories
        plot_trajectories(scenario, [result], args.plot, title=f"{scenario.name}: {args.method}")
    if not args.quiet:
        print(result.summary(), file=sys.stderr)
        if not result.converged:
            print(f"not converged: {result.message}", file=sys.stderr)
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def cmd_reproduce(args) -> int:
    from .report import reproduce

    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ScenarioError("exists and is not a folder", "--out", args.out)
    path = reproduce(args.out, quick=args.quick, log=lambda m: print(m, file=sys.stderr, flush=True))
    print(path)
    return EXIT_OK


def cmd_bench(args) -> int:
    import json
    from .bench import format_suite, run_suite
    from .results import write_text_atomic
    if args.json:
        _check_output_path(args.json, "--json")
    out = run_suite(quick=args.quick, log=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        write_text_atomic(args.json, json.dumps(out, indent=1) + "\n")
    print(format_suite(out))
    return EXIT_OK


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        return {"solve": cmd_solve, "reproduce": cmd_reproduce, "bench": cmd_bench}[args.command](args)
    except ScenarioError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a failure inside a solver or a bug: say so, briefly
        if os.environ.get("APF_OCP_DEBUG"):
            raise
        print(f"failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} "
              "(set APF_OCP_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_NOT_CONVERGED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
