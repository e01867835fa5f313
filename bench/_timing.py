"""Shared timing helper of the benchmarks."""

from __future__ import annotations

import statistics
import time


def median_time(fn, repeats: int = 7, number: int = 1) -> float:
    """Median over *repeats* of the mean wall time of *number* calls of *fn* (s)."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        out.append((time.perf_counter() - t0) / number)
    return statistics.median(out)
