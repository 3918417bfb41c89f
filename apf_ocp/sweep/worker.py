"""What a worker runs: one group of cases (one resolved scenario, every method variant
of the study), each into a record.  A worker process keeps the last few scenarios it
loaded (``SCENARIO_CACHE`` of them, keyed by file, overrides and variant), so their
compiled models are built once and reused by every case that shares them."""
from __future__ import annotations

import math
import os
import socket
import time
import traceback
from collections import OrderedDict

SCENARIO_CACHE = 8
#: the Result's figures a record keeps (the full Result JSON is optional)
FIGURES = ("status", "t_f", "x_distance_from_goal", "position_error", "final_speed", "total_distance", "message",
           "compute", "counters", "warnings", "converged")

_scenarios: OrderedDict = OrderedDict()  # per worker process: (path, overrides, oracle) -> Scenario


class CaseTimeLimit(Exception):
    """Raised from the progress callback when a closed-loop run passes its time limit."""


def _scenario(path, pairs, oracle):
    from ..scenario.scenario_file import apply_overrides, read_toml, scenario_from_dict
    from .study import resolved
    key = (path, repr(pairs), oracle)
    if key in _scenarios:
        _scenarios.move_to_end(key)
        return _scenarios[key]
    sc = scenario_from_dict(apply_overrides(read_toml(path), [tuple(p) for p in pairs]), source=path)
    sc = resolved(sc, oracle)
    _scenarios[key] = sc
    while len(_scenarios) > SCENARIO_CACHE:
        _scenarios.popitem(last=False)
    return sc


def finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite(v) for v in value]
    return value


def blank_record(case: dict) -> dict:
    """A case's record before it has run: its identity, parameters and no error."""
    from ..version import __version__
    return {"case_id": case["case_id"], "group": case["group"], "pair": case.get("pair"), "method": case["label"],
            "method_name": case["method"], "params": case["params"], "repeat": case["repeat"],
            "version": __version__, "worker": f"{socket.gethostname()}:{os.getpid()}", "error": None}


def run_case(path, case: dict, time_limit_s: float, keep_result: bool = False) -> dict:
    """One case -> its record (an error is recorded with its message; Ctrl-C raises
    KeyboardInterrupt and records nothing, so a resume reruns the case)."""
    from ..api import solve
    from ..errors import caused_by_interrupt
    from ..sim.results import finished
    record = blank_record(case)
    tic = time.perf_counter()

    def progress(t, t_max):
        if time.perf_counter() - tic > time_limit_s:
            raise CaseTimeLimit(f"time limit of {time_limit_s:g} s exceeded at t = {t:.4g} s of the run")
    try:
        sc = _scenario(path, case["pairs"], case["oracle"])
        result = finished(solve(sc, case["method"], progress=progress))  # Ctrl-C: no record at all
        d = result.to_dict()
        record.update({k: d.get(k) for k in FIGURES})
        wall = time.perf_counter() - tic
        if wall > time_limit_s:  # a method without progress calls (the OCP) is checked after the fact
            record["error"] = f"time limit of {time_limit_s:g} s exceeded: the case took {wall:.3g} s"
            record["status"] = "time_limit"
        if keep_result:
            record["result"] = d
    except CaseTimeLimit as exc:
        record.update(status="time_limit", error=str(exc))
    except Exception as exc:  # a bad case or a failure inside a solver: recorded, the sweep goes on
        if caused_by_interrupt(exc):  # Ctrl-C inside a CasADi call can come as a SystemError
            raise KeyboardInterrupt from exc
        last = traceback.extract_tb(exc.__traceback__)[-1]
        record.update(status="error", error=f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} "
                                            f"({os.path.basename(last.filename)}:{last.lineno})")
    record["wall_s"] = time.perf_counter() - tic
    return finite(record)


def run_group(path, cases: list, time_limit_s: float, keep_result: bool = False) -> list:
    """Every case of one group, in order (on a Dask worker, or in this process)."""
    return [run_case(path, c, time_limit_s, keep_result) for c in cases]
