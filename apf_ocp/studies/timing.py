"""Wall-clock timing of repeated calls: every figure a median over repeats, and says how many."""
from __future__ import annotations

import statistics
import time


def timed(fn, repeats: int):
    """Call ``fn()`` ``repeats`` times; returns (last value, stats dict of seconds)."""
    times, value = [], None
    for _ in range(repeats):
        tic = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - tic)
    return value, {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
                   "repeats": repeats}
