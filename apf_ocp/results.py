"""Results are data: one dataclass that round-trips through JSON.

What the CLI prints, the report tabulates, the plots draw and the benchmarks
time is a :class:`Result`.  Its JSON is the contract of DESIGN.md.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field
from typing import Any

STATUSES = ("converged", "not_converged", "infeasible", "failed")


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
    def from_dict(cls, d: dict) -> "Result":
        known = {f for f in cls.__dataclass_fields__}
        kw = {k: v for k, v in d.items() if k in known}
        kw["compute"] = Compute(**d.get("compute", {}))
        kw["extra"] = {k: v for k, v in d.items() if k not in known and k != "converged"}
        return cls(**kw)

    @classmethod
    def from_json(cls, text: str) -> "Result":
        return cls.from_dict(json.loads(text))

    def save(self, path) -> None:
        """Write the JSON atomically: an existing file is replaced only once the
        new one is complete, so a failure never leaves half a result."""
        write_text_atomic(path, self.to_json() + "\n")

    def summary(self) -> str:
        def f(value, digits=3):
            return "n/a" if value is None else f"{value:.{digits}f}"
        return (f"{self.method} on {self.scenario}: {self.status}; t_f = {f(self.t_f)} s, "
                f"x-distance from goal = {f(self.x_distance_from_goal)} m, position error = "
                f"{f(self.position_error)} m, final speed = {f(self.final_speed)} m/s, "
                f"total distance = {f(self.total_distance, 2)} m; compute {self.compute.total_s:.3f} s "
                f"(build {self.compute.build_s:.3f} s, solve {self.compute.solve_s:.3f} s)")


def write_text_atomic(path, text: str) -> None:
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".part")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
