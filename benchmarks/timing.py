"""The one timing helper of the benchmarks: the median wall time of repeated calls."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def median_ms(fn: Callable[[], object], repeats: int, warmup: int = 0) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls after ``warmup`` untimed ones [ms].

    The median, not the mean: on a shared machine a few calls are slowed by other
    processes, and the median ignores them.
    """
    for _ in range(warmup):
        fn()
    times = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return 1e3 * float(np.median(times))
