"""Small statistics shared by evaluation and reward metrics (NumPy, host side)."""

from __future__ import annotations

import math

import numpy as np


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (default 95 %). Returns (low, high) in [0, 1]."""
    if n <= 0:
        raise ValueError(f"n must be > 0, got {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, {n}], got {successes}")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def paired_exact_test(before: str, after: str) -> dict:
    """Exact McNemar test of two controllers on the same episodes (same layouts, same base-noise seeds).

    before, after: outcome strings of equal length, one character per episode ("1" success, "0" failure), as
    `irr_jax.evaluation.summarize` writes them. Only the discordant episodes carry information: `improved` (failed
    before, succeeded after) and `worsened`; under "no difference" each is a fair coin, so the two-sided p-value is
    the binomial tail of min(improved, worsened) in improved + worsened, doubled (capped at 1).
    """
    if len(before) != len(after):
        raise ValueError(f"outcome strings differ in length: {len(before)} vs {len(after)} (not the same episodes)")
    if set(before + after) - {"0", "1"}:
        raise ValueError("outcome strings must hold only '0' and '1'")
    improved = sum(b == "0" and a == "1" for b, a in zip(before, after, strict=True))
    worsened = sum(b == "1" and a == "0" for b, a in zip(before, after, strict=True))
    n = improved + worsened
    tail = sum(math.comb(n, i) for i in range(min(improved, worsened) + 1)) / 2 ** n if n else 1.0
    return {"episodes": len(before), "improved": improved, "worsened": worsened,
            "p_value": min(1.0, 2 * tail)}


def p_text(p: float, sep: str = " ") -> str:
    """A p-value as printed in the reports: 'p = 0.118', or 'p < 0.001' where three decimals would show 0.000
    (sep: what stands around the sign; "" for the compact table cells 'p=0.118', 'p<0.001')."""
    return f"p{sep}<{sep}0.001" if p < 1e-3 else f"p{sep}={sep}{p:.3f}"


def bootstrap_interval(values: np.ndarray, statistic, rng: np.random.Generator, n_boot: int = 1000,
                       level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of `statistic(resampled values)` over the first axis."""
    values = np.asarray(values)
    if values.shape[0] < 2:
        raise ValueError(f"bootstrap needs at least 2 samples, got {values.shape[0]}")
    idx = rng.integers(0, values.shape[0], size=(n_boot, values.shape[0]))
    stats = np.array([statistic(values[i]) for i in idx])
    lo, hi = np.nanquantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)
