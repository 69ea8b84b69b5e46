"""Shared pieces of the benchmark scripts: median timing of a jitted call, and the JSON report tail."""

from __future__ import annotations

import json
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


def emit(report: dict, out: str | None) -> None:
    text = json.dumps(report, indent=2)
    print(text)
    if out:
        with open(out, "w") as f:
            f.write(text + "\n")
