"""``DIR/results.jsonl``: one JSON line per finished case, written whole and flushed
to disk before the next, so a crash (kill -9 of the client or a worker) loses only
the cases in flight.  A torn last line is ignored when reading and cut off before
the next append; a case that appears twice (it cannot, but a copied file might) counts once."""
from __future__ import annotations

import json
import os

RESULTS = "results.jsonl"


def read_records(folder) -> dict:
    """{case_id: record} of every complete line (the last one of a case_id wins)."""
    path = os.path.join(folder, RESULTS)
    out = {}
    if not os.path.exists(path):
        return out
    with open(path, "rb") as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                continue
            if isinstance(rec, dict) and isinstance(rec.get("case_id"), str):
                out[rec["case_id"]] = rec
    return out


class Appender:
    """Appends records to ``DIR/results.jsonl``, each as one whole line, flushed and
    fsync'ed; on opening, a torn last line is cut off."""

    def __init__(self, folder):
        os.makedirs(folder, exist_ok=True)
        self.path = os.path.join(folder, RESULTS)
        _cut_torn_tail(self.path)
        self.fh = open(self.path, "ab")

    def write(self, record: dict) -> None:
        line = json.dumps(record, sort_keys=True, allow_nan=False, default=str).encode() + b"\n"
        self.fh.write(line)
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _cut_torn_tail(path) -> None:
    """A last line without its newline: kept (newline added) when it is a whole record,
    else cut off (a write the crash tore)."""
    if not os.path.exists(path):
        return
    with open(path, "rb+") as fh:
        data = fh.read()
        if not data or data.endswith(b"\n"):
            return
        start = data.rfind(b"\n") + 1
        try:
            whole = isinstance(json.loads(data[start:]).get("case_id"), str)
        except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
            whole = False
        if whole:
            fh.write(b"\n")
        else:
            fh.truncate(start)
