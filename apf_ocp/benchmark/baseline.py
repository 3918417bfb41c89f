"""``--baseline OLD.json``: each record's medians against the same record of an earlier run.

A median is **slower** when it exceeds the old one by more than ``noise`` (a
fraction, 0.25 by default) *and* by more than ``min_change_s`` seconds (2 ms by
default), **faster** in the mirror case, and the **same** otherwise; both
thresholds come from the spec (``noise``, ``min_change_s``) and can be set on the
command line (``--noise``, ``--min-change``).  The thresholds are wide because
shared machines are noisy: medians of 7 repeats here move by 10-20% from run to
run.  Records are matched by case, method, variant and size; a record is as
slow as its slowest median.  A record that converged before and does not now is
slower; one whose t_f moved by more than ``T_F_RTOL`` is **changed** (a different
answer).  Any slower or changed record makes ``apf-ocp bench`` exit 3.
"""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import ScenarioError
from .measure import MEDIANS

#: a record's t_f that moved by more than this (relative) is "changed": a different answer, not noise
T_F_RTOL = 1e-4


def load_baseline(path) -> dict:
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ScenarioError(f"cannot read it: {exc.strerror or exc}", "--baseline", str(path)) from None
    except ValueError as exc:
        raise ScenarioError(f"not JSON: {exc}", "--baseline", str(path)) from None
    if not isinstance(data, dict) or not isinstance(data.get("records"), list):
        raise ScenarioError("not a results.json of apf-ocp bench (no records)", "--baseline", str(path))
    return data


def _key(r: dict) -> tuple:
    return (r.get("case"), r.get("method"), r.get("variant"), r.get("nodes"), r.get("horizon"))


def compare(records: list, old: dict, noise: float, min_change_s: float, source: str = "") -> dict:
    """Mark each record with ``baseline`` = {verdict, fields}; returns the summary."""
    by_key = {_key(r): r for r in old["records"]}
    counts = {"slower": 0, "changed": 0, "faster": 0, "same": 0, "missing": 0}
    for r in records:
        o = by_key.get(_key(r))
        if o is None:
            r["baseline"] = {"verdict": "missing", "fields": {}}
            counts["missing"] += 1
            continue
        fields = {}
        for k in MEDIANS:
            new, before = r.get(k), o.get(k)
            if not isinstance(new, (int, float)) or not isinstance(before, (int, float)):
                continue
            if new > before * (1 + noise) and new - before > min_change_s:
                verdict = "slower"
            elif new < before / (1 + noise) and before - new > min_change_s:
                verdict = "faster"
            else:
                verdict = "same"
            fields[k] = {"old": before, "new": new, "ratio": new / before if before else None, "verdict": verdict}
        if o.get("status") == "converged" and r.get("status") != "converged":
            fields["status"] = {"old": o.get("status"), "new": r.get("status"), "verdict": "slower"}
        t_new, t_old = r.get("t_f"), o.get("t_f")
        if isinstance(t_new, (int, float)) and isinstance(t_old, (int, float)) and \
                abs(t_new - t_old) > T_F_RTOL * max(1.0, abs(t_old)):
            fields["t_f"] = {"old": t_old, "new": t_new, "verdict": "changed"}
        verdicts = {f["verdict"] for f in fields.values()}
        verdict = ("slower" if "slower" in verdicts else "changed" if "changed" in verdicts
                   else "faster" if "faster" in verdicts else "same")
        r["baseline"] = {"verdict": verdict, "fields": fields}
        counts[verdict] += 1
    return {"file": source, "commit": old.get("environment", {}).get("git_commit", "unknown"), "noise": noise,
            "min_change_s": min_change_s, **counts}
