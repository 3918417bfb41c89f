"""Results are data: one dataclass that round-trips through JSON.

What the CLI prints, the report tabulates, the plots draw and the benchmarks
time is a :class:`Result`.  Its JSON is the contract of DESIGN.md.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field
from typing import Any

from ..errors import ScenarioError

#: every status a Result may have (docs/api.md#statuses)
STATUSES = ("converged", "not_converged", "infeasible", "hit_bank", "collision", "diverged", "interrupted",
            "left_grid")


@dataclass
class Compute:
    """Compute times [s]: build (compile + setup) apart from solve (the run itself)."""
    total_s: float = 0.0
    build_s: float = 0.0
    solve_s: float = 0.0
    steps: int = 0
    per_step_median_s: float = 0.0
    per_step_max_s: float = 0.0
    iterations: int = 0


@dataclass
class Result:
    method: str
    scenario: str
    status: str
    t_f: float
    final_state: dict
    x_distance_from_goal: float
    position_error: float
    final_speed: float
    total_distance: float
    compute: Compute
    trajectory: dict
    controls: dict
    message: str = ""
    counters: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["converged"] = self.converged
        extra = d.pop("extra")
        d.update(extra)
        return _clean(d)

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict, source: str = "<json>") -> "Result":
        """Rebuild a Result from its JSON object; bad data (not an object, a required
        key missing, a value of the wrong type) is a ScenarioError naming ``source``."""
        check_result_dict(cls, d, source)
        known = {f for f in cls.__dataclass_fields__}
        kw = {k: v for k, v in d.items() if k in known}
        kw["compute"] = Compute(**{k: (math.nan if v is None else v) for k, v in d.get("compute", {}).items()})
        kw["extra"] = {k: v for k, v in d.items() if k not in known and k != "converged"}
        return cls(**kw)

    @classmethod
    def from_json(cls, text, source: str = "<json>") -> "Result":
        """A Result from JSON text; text that is not a result's JSON is a ScenarioError."""
        if not isinstance(text, (str, bytes, bytearray)):
            raise ScenarioError(f"expected JSON text, got {type(text).__name__}", source=source)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError(f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})",
                                source=source) from None
        except (ValueError, RecursionError) as exc:  # undecodable bytes, absurd nesting
            raise ScenarioError(f"not valid JSON: {type(exc).__name__}", source=source) from None
        return cls.from_dict(data, source)

    @classmethod
    def load(cls, path) -> "Result":
        """A Result from a JSON file (as :meth:`save` writes); errors name the file."""
        path = os.fspath(path)
        try:
            with open(path, "rb") as fh:
                text = fh.read()
        except FileNotFoundError:
            raise ScenarioError("no such file", source=path) from None
        except IsADirectoryError:
            raise ScenarioError("is a directory, not a result file", source=path) from None
        except OSError as exc:
            raise ScenarioError(f"cannot read: {exc.strerror or exc}", source=path) from None
        return cls.from_json(text, source=path)

    def save(self, path) -> None:
        """Write the JSON atomically: an existing file is replaced only once the
        new one is complete, so a failure never leaves half a result."""
        write_text_atomic(path, self.to_json() + "\n")

    def summary(self) -> str:
        """One line, led by the status and the message, then the metrics.  An OCP that did
        not converge reports its plan re-simulated on the true plant, so its metrics are that
        run's (docs/api.md#statuses)."""
        def f(value, digits=3):
            return "n/a" if not isinstance(value, (int, float)) else f"{value:.{digits}f}"
        head = f"{self.method} on {self.scenario}: {self.status}" + (f": {self.message}" if self.message else "")
        where = (f"x-distance from goal = {f(self.x_distance_from_goal)} m, position error = "
                 f"{f(self.position_error)} m")
        c = self.compute
        return (f"{head}; t_f = {f(self.t_f)} s, {where}, final speed = {f(self.final_speed)} m/s, "
                f"total distance = {f(self.total_distance, 2)} m; compute {f(c.total_s)} s "
                f"(build {f(c.build_s)} s, solve {f(c.solve_s)} s)")


def _json_kind(value) -> str:
    """What a JSON value is, in JSON's words."""
    if value is None:
        return "null"
    for kinds, name in ((bool, "a boolean"), ((int, float), "a number"), (str, "a string"), (dict, "an object"),
                        ((list, tuple), "an array")):
        if isinstance(value, kinds):
            return name
    return type(value).__name__


_EXPECTED = {"str": (str, "a string"), "dict": (dict, "an object"), "list": (list, "an array"),
             "Compute": (dict, "an object")}


def check_result_dict(cls, d, source: str = "<json>") -> None:
    """Check a Result's JSON object against the dataclass's fields: every field
    without a default present; strings, objects and arrays where the field's type
    says so; numbers (or null, as NaN is written) for the floats."""
    from dataclasses import MISSING, fields

    if not isinstance(d, dict):
        raise ScenarioError(f"expected a JSON object (a result), got {_json_kind(d)}", source=source)
    specs = [f for f in fields(cls) if f.name != "extra"]
    missing = [f.name for f in specs if f.default is MISSING and f.default_factory is MISSING and f.name not in d]
    if missing:
        raise ScenarioError(f"missing required key(s) of a result: {', '.join(missing)}", missing[0], source)
    for f in specs:
        if f.name not in d:
            continue
        value, kind = d[f.name], str(f.type)
        if kind in _EXPECTED and not isinstance(value, _EXPECTED[kind][0]):
            raise ScenarioError(f"expected {_EXPECTED[kind][1]}, got {_json_kind(value)}", f.name, source)
        if kind == "float" and value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise ScenarioError(f"expected a number, got {_json_kind(value)}", f.name, source)
    compute = d.get("compute", {})
    names = [f.name for f in fields(Compute)]
    for key, value in compute.items():
        if key not in names:
            raise ScenarioError(f"unknown key; expected one of {', '.join(names)}", f"compute.{key}", source)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise ScenarioError(f"expected a number, got {_json_kind(value)}", f"compute.{key}", source)


@contextlib.contextmanager
def atomic_file(path):
    """Yield a temporary name beside ``path`` (same folder, same suffix, so a figure's
    format follows it) for the caller to write; it becomes ``path`` (``os.replace``)
    only when the block ends normally, and is removed otherwise (an error, Ctrl-C): a
    file is never half-written."""
    path = os.fspath(path)
    folder, name = os.path.split(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=f".part{os.path.splitext(name)[1]}")
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it 0600; a result is a file like any other
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text_atomic(path, text: str) -> None:
    """``text`` to ``path`` through :func:`atomic_file`."""
    with atomic_file(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)


def finished(result: Result) -> Result:
    """``result``, unless Ctrl-C stopped its run: then KeyboardInterrupt.  An interrupted
    run is never a result: only ``apf-ocp solve`` keeps one (the trajectory so far, its
    status ``interrupted``, exit 130); a study, a sweep or a benchmark stops."""
    if result.status == "interrupted":
        raise KeyboardInterrupt(result.message)
    return result


def _clean(obj: Any):
    """NumPy scalars/arrays -> plain floats and lists; NaN/inf -> None (valid JSON)."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if np is not None and isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if np is not None and isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
