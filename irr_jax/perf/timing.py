"""Shared pieces of the benchmarks: median and chained best timing of a jitted call (the report's printing is the
command line's: `irr_jax.cli.bench.emit`)."""

from __future__ import annotations

import time

import jax
import numpy as np


def median_seconds(f, *args, reps: int = 5) -> float:  # reps: timed calls
    """Median wall time of f(*args) after one warm-up call (blocks on the results)."""
    jax.block_until_ready(f(*args))
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def best_chained_seconds(f, x, reps: int = 3) -> tuple[float, object]:
    """Best wall time of x = f(x)[0] over `reps` calls, each starting from the previous one's result (unlike
    `median_seconds`), after one untimed call (compile, warm-up): for stateful loops (a training epoch, an env run)
    whose later calls differ from the first. Returns (seconds, the last x)."""
    x = f(x)[0]
    jax.block_until_ready(x)
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        x = f(x)[0]
        jax.block_until_ready(x)
        best = min(best, time.perf_counter() - t0)
    return best, x

