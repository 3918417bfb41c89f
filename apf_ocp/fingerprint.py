"""A scenario (or any of its parts) as plain JSON-able data, and a digest of it: what
code-generation exports and sweep cases are identified by."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path


def plain(value):
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, (tuple, set)):
        return list(value)
    if isinstance(value, Path):
        return str(value)
    return repr(value)


def tree(obj):
    """A JSON-able description of a scenario part (dataclasses by their fields)."""
    if callable(getattr(obj, "fingerprint", None)):  # gridded data: its grid and a digest of its values
        return {"type": type(obj).__name__, **obj.fingerprint()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"type": type(obj).__name__,
                **{f.name: tree(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.name != "source"}}
    if isinstance(obj, (list, tuple)):
        return [tree(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): tree(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, float):
        return repr(obj)
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if callable(obj):
        return f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', type(obj).__name__)}"
    return f"{type(obj).__name__}"



def source_digest() -> str:
    """sha256 of the package's own source (every ``.py`` and ``.c`` under ``apf_ocp/``, in path order): what a
    result cached on disk (a C export, a time-to-go field) is keyed on besides its inputs, so any
    change to the code that computed it computes it again."""
    return hashlib.sha256(b"".join(p.read_bytes() for p in source_files())).hexdigest()


def source_files() -> list[Path]:
    """Every ``.py`` and ``.c`` file of the package (the compiled time-to-go kernel, the codegen
    templates), subpackages included, in path order."""
    package = Path(__file__).resolve().parent
    return sorted([*package.rglob("*.py"), *package.rglob("*.c")])


def digest(payload) -> str:
    """sha256 of ``payload`` as canonical JSON (sorted keys; non-JSON values by :func:`plain`)."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=plain).encode()).hexdigest()
