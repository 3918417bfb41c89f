"""Value checks shared by scenario files and Python constructors.

Each returns the cleaned value or raises :class:`ScenarioError` naming the key.
"""
from __future__ import annotations

import difflib
import math

from .errors import ScenarioError

#: no length, speed or gain in a scenario needs more; larger values overflow the model
MAX_MAGNITUDE = 1e12

#: what a planner may know of the current, besides a scale factor
KNOWLEDGES = ("full", "none")


def number(value, key, *, positive=False, nonnegative=False, allow_inf=False, lo=None, hi=None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"expected a number, got {type(value).__name__} {value!r}", key)
    try:
        value = float(value)
    except OverflowError:
        raise ScenarioError(f"number too large: {str(value)[:20]}...", key) from None
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ScenarioError(f"expected a finite number, got {value!r}", key)
    if math.isfinite(value) and abs(value) > MAX_MAGNITUDE:
        raise ScenarioError(f"{value:g} is beyond the supported magnitude {MAX_MAGNITUDE:g}", key)
    if positive and not value > 0:
        raise ScenarioError(f"must be positive, got {value:g}", key)
    if nonnegative and value < 0:
        raise ScenarioError(f"must not be negative, got {value:g}", key)
    return _within(value, key, lo, hi)


def vector2(value, key) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ScenarioError(f"expected a pair [x, y], got {value!r}", key)
    return (number(value[0], f"{key}[0]"), number(value[1], f"{key}[1]"))


def matrix2(value, key, *, psd=True) -> tuple:
    """A 2x2 matrix, or a number meaning that times the identity."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        v = number(value, key, nonnegative=psd)
        return ((v, 0.0), (0.0, v))
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ScenarioError(f"expected a 2x2 matrix [[a, b], [c, d]] or a number, got {value!r}", key)
    rows = tuple(vector2(row, f"{key}[{i}]") for i, row in enumerate(value))
    if psd:
        (a, b), (c, d) = rows
        if abs(b - c) > 1e-12 * max(1.0, abs(b), abs(c)):
            raise ScenarioError("must be symmetric", key)
        if a < 0 or d < 0 or a * d - b * c < -1e-15:
            raise ScenarioError("must be positive semidefinite", key)
    return rows


def boolean(value, key) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(f"expected true or false, got {value!r}", key)
    return value


def choice(value, key, choices) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"expected one of {', '.join(choices)}, got {value!r}", key)
    if value not in choices:
        hint = difflib.get_close_matches(value, choices, n=1)
        extra = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise ScenarioError(f"unknown value {value!r}; choose one of {', '.join(choices)}{extra}", key)
    return value


def string(value, key) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"expected a string, got {type(value).__name__} {value!r}", key)
    return value


def knowledge(value, key) -> float:
    """Planner knowledge of the current: "full" (1), "none" (0), or a scale factor."""
    if isinstance(value, str):
        return {"full": 1.0, "none": 0.0}[choice(value, key, KNOWLEDGES)]
    return number(value, key, nonnegative=True, hi=10.0)


def knows(value, key) -> float:
    """true/"full" -> 1, false/"none" -> 0, or a scale factor."""
    if isinstance(value, bool):
        return 1.0 if value else 0.0
    return knowledge(value, key)


def integer(value, key, lo=None, hi=None) -> int:
    """A whole number (a whole float such as 30.0 becomes 30), within [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ScenarioError(f"expected a whole number, got {value!r}", key)
    return _within(value, key, lo, hi)


def _within(value, key, lo, hi):
    """``value`` if it lies in [lo, hi] (either bound may be None)."""
    if lo is not None and value < lo:
        raise ScenarioError(f"must be at least {lo:g}, got {value:g}", key)
    if hi is not None and value > hi:
        raise ScenarioError(f"must be at most {hi:g}, got {value:g}", key)
    return value
