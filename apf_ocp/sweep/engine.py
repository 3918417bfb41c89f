"""Run a study's cases on Dask (a LocalCluster here, or an existing scheduler), or
serially in this process, appending each finished case to ``DIR/results.jsonl``.

The same command again skips every case already recorded (``--retry-failed`` reruns
those recorded with an error), so a sweep killed at any point, client or workers,
resumes where it stopped: only the cases in flight are lost, none is duplicated.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import threading
import time
from collections import Counter, defaultdict

from ..errors import ScenarioError
from ..sim.results import write_text_atomic
from .store import Appender, read_records
from .worker import finite, blank_record, run_case, run_group

EXECUTORS = ("local", "dask", "serial")
RESULT_DIR = "results"


def _dask():
    try:
        import distributed  # noqa: F401  (dask.distributed)
    except ImportError:
        raise ScenarioError('needs Dask: pip install "apf-ocp[dist]" (or use --executor serial)', "--executor",
                            "apf-ocp") from None
    return distributed


def _warm():
    """Import the package on a worker before the clock starts (the first import costs ~1 s)."""
    import apf_ocp.api  # noqa: F401
    return os.getpid()


def plan(study, folder, retry_failed=False):
    """(cases, groups to run {group: [case dicts]}, records already there)."""
    cases = study.case_list()
    records = read_records(folder)
    skip = {cid for cid, r in records.items()  # an "interrupted" record (older versions wrote them) is no result
            if r.get("status") != "interrupted" and (r.get("error") is None or not retry_failed)}
    groups = defaultdict(list)
    for c in cases:
        if c.case_id in skip:
            continue
        groups[c.group].append({"case_id": c.case_id, "group": c.group, "pair": pair_key(c), "label": c.variant.label,
                                "method": c.variant.method, "oracle": c.variant.oracle, "params": c.params,
                                "repeat": c.repeat, "pairs": [list(p) for p in c.overrides]})
    return cases, dict(groups), records


def pair_key(case) -> str:
    """What the cases of one scenario share across runs of a study (its parameters and
    repeat): the report pairs a method with the reference by it."""
    from ..fingerprint import digest
    return digest({"params": case.params, "repeat": case.repeat})[:16]


def _write_study(study, folder, cases):
    info = {"name": study.name, "description": study.description, "study_file": os.path.abspath(study.path),
            "scenario": os.path.abspath(study.scenario_path), "methods": [v.__dict__ for v in study.variants],
            "reference": study.reference, "grid": study.grid, "random": study.random, "repeats": study.repeats,
            "time_limit_s": study.time_limit_s, "cases": len(cases), "case_ids": [c.case_id for c in cases],
            "swept": sorted(set(study.grid) | set(study.random.get("keys", {})))}
    write_text_atomic(os.path.join(folder, "study.json"), json.dumps(info, indent=1, default=list) + "\n")


class _Bar:
    """tqdm when it is there and stderr is a terminal; else a line every 10%."""

    def __init__(self, total, quiet):
        self.total, self.n, self.quiet, self.tic, self.bar = total, 0, quiet, time.perf_counter(), None
        if not quiet and sys.stderr.isatty():
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, unit="case", file=sys.stderr, dynamic_ncols=True)
            except ImportError:
                pass

    def update(self, k):
        self.n += k
        if self.bar is not None:
            self.bar.update(k)
        elif not self.quiet and self.total and (self.n * 10 // self.total) != ((self.n - k) * 10 // self.total):
            el = time.perf_counter() - self.tic
            eta = el / self.n * (self.total - self.n)
            print(f"  {self.n}/{self.total} cases, {el:.0f} s, ETA {eta:.0f} s", file=sys.stderr)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _store(out, appender, rec, keep):
    from .study import json_safe
    rec = finite(json_safe(rec))
    if keep and "result" in rec:
        path = os.path.join(out, RESULT_DIR, f"{rec['case_id']}.json")
        write_text_atomic(path, json.dumps(rec.pop("result"), indent=1) + "\n")
    appender.write(rec)


@contextlib.contextmanager
def _workers_ignore_ctrl_c():
    """SIGINT ignored while the local workers start: they inherit it, so Ctrl-C at the
    terminal (sent to every process of the group) stops this process alone, which
    closes the cluster, and no worker prints a KeyboardInterrupt traceback.  A press
    in these seconds is not heard."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is \
        threading.main_thread() else None
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _close(client, cluster, cancel, local_pids) -> None:
    """Close the Dask client and cluster.  Interrupted (``cancel``: the sweep's
    futures), the local workers (``local_pids``) are killed first, as a worker busy in a
    case would hold the cluster's close for seconds, and the futures cancelled (a
    scheduler's workers finish the case in hand); Ctrl-C again meanwhile, and Dask's
    complaints about the workers and tasks it loses, are not heard."""
    import logging
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is \
        threading.main_thread() else None
    quiet = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
    levels = [q.level for q in quiet]
    try:
        if cancel:
            for q in quiet:
                q.setLevel(logging.CRITICAL)
            for pid in local_pids:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            client.cancel(list(cancel))
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    finally:
        for q, level in zip(quiet, levels):
            q.setLevel(level)
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def run_sweep(study, out, executor="local", scheduler=None, workers=None, retry_failed=False,
              keep_results=False, quiet=False, log=None) -> dict:
    """Run every pending case; returns a summary {cases, skipped, ran, errors, wall_s,
    throughput (cases/s, after the workers' warm-up), by_method}."""
    if executor not in EXECUTORS:
        raise ScenarioError(f"unknown executor {executor!r}; one of {', '.join(EXECUTORS)}", "--executor",
                            "apf-ocp")
    if executor == "dask" and not scheduler:
        raise ScenarioError("--executor dask needs --scheduler tcp://HOST:PORT", "--scheduler", "apf-ocp")
    if scheduler and executor != "dask":
        raise ScenarioError("--scheduler goes with --executor dask", "--scheduler", "apf-ocp")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ScenarioError(f"expected a whole number >= 1, got {workers!r}", "--workers", "apf-ocp")
    say = log or (lambda m: None)
    cases, groups, records = plan(study, out, retry_failed)
    os.makedirs(out, exist_ok=True)
    if keep_results:
        os.makedirs(os.path.join(out, RESULT_DIR), exist_ok=True)
    _write_study(study, out, cases)
    pending = sum(len(g) for g in groups.values())
    say(f"{study.name}: {len(cases)} cases, {len(cases) - pending} already in {out}, {pending} to run")
    summary = {"cases": len(cases), "skipped": len(cases) - pending, "ran": 0, "errors": 0, "executor": executor}
    bar, client, cluster, futures, pids = _Bar(pending, quiet), None, None, {}, {}
    tic = time.perf_counter()
    try:
        with Appender(out) as appender:
            if groups and executor == "serial":
                tic = time.perf_counter()
                for gid in sorted(groups):
                    for case in groups[gid]:  # each case stored as it ends: Ctrl-C keeps every finished one
                        rec = run_case(study.scenario_path, case, study.time_limit_s, keep_results)
                        _store(out, appender, rec, keep_results)
                        summary["ran"] += 1
                        summary["errors"] += rec["error"] is not None
                        bar.update(1)
            elif groups:
                distributed = _dask()
                if executor == "local":
                    with _workers_ignore_ctrl_c():
                        cluster = distributed.LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                                           threads_per_worker=1, processes=True,
                                                           dashboard_address=None)
                    client = distributed.Client(cluster)
                else:
                    try:
                        client = distributed.Client(scheduler, timeout="20s")
                    except (OSError, TimeoutError, ValueError) as exc:
                        raise ScenarioError(f"cannot reach the scheduler: {exc}", "--scheduler", "apf-ocp") from None
                pids = client.run(_warm)  # {worker address: its process id}
                summary["workers"] = len(pids)
                say(f"{summary['workers']} Dask worker(s) at {client.scheduler.address}")
                tic = time.perf_counter()
                futures = {client.submit(run_group, study.scenario_path, groups[g], study.time_limit_s, keep_results,
                                         pure=False, key=f"apf-ocp-group-{g}-{groups[g][0]['case_id'][:12]}"): g
                           for g in sorted(groups)}
                for fut in distributed.as_completed(futures):
                    try:
                        recs = fut.result()
                    except Exception as exc:  # the worker died (KilledWorker) or the task could not run
                        recs = [dict(blank_record(c), status="error", error=f"{type(exc).__name__}: {exc}",
                                     worker=None) for c in groups[futures[fut]]]
                    for rec in recs:
                        _store(out, appender, rec, keep_results)
                        summary["ran"] += 1
                        summary["errors"] += rec.get("error") is not None
                        bar.update(1)
    except KeyboardInterrupt:
        summary["interrupted"] = True
    finally:
        bar.close()
        _close(client, cluster, futures if summary.get("interrupted") else None,
               list(pids.values()) if cluster is not None else [])
    summary["wall_s"] = time.perf_counter() - tic
    summary["throughput"] = summary["ran"] / summary["wall_s"] if summary["ran"] and summary["wall_s"] > 0 else 0.0
    final = read_records(out)
    ids = {c.case_id for c in cases}
    mine = [r for cid, r in final.items() if cid in ids]
    by = defaultdict(Counter)
    for r in mine:
        by[r["method"]][r.get("status") or "error"] += 1
    summary["by_method"] = {m: dict(c) for m, c in by.items()}
    summary["recorded"] = len(mine)
    return summary
