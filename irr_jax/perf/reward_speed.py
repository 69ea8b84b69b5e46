"""kNN reward and ablation-grid throughput, printed as JSON.

    irr-jax bench reward --quick      # tiny CPU version, same keys
    irr-jax bench reward              # GPU: 4096 x 10k x 2176 and 65536 x 100k x 1024; 1020-config grid

Floor: the kNN is a [Q, d] x [d, N] matrix product (2 Q N d FLOPs) plus a top-k over [Q, N]; the ceiling is a
float32 matrix product at the same precision (HIGHEST) measured in the same run on the same device.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.perf.timing import median_seconds
from irr_jax.rewards import AblationGrid, knn_distance, normalize, run_ablation


def matmul_ceiling(n: int) -> float:
    a = jax.random.normal(jax.random.PRNGKey(0), (n, n), jnp.float32)
    f = jax.jit(lambda x: jnp.matmul(x, x, precision=jax.lax.Precision.HIGHEST))
    return 2 * n**3 / median_seconds(f, a)


def bench_knn(q: int, n: int, d: int, k: int, chunk: int | None) -> dict:
    kz, kb = jax.random.split(jax.random.PRNGKey(1))
    z = normalize(jax.random.normal(kz, (q, d)))
    bank = normalize(jax.random.normal(kb, (n, d)))
    f = jax.jit(lambda z, b: knn_distance(z, b, k, chunk_size=chunk))
    t = median_seconds(f, z, bank)
    flops = 2.0 * q * n * d
    return {"queries": q, "references": n, "dim": d, "k": k, "chunk_size": chunk, "seconds": t,
            "ms": 1e3 * t, "tflops": flops / t / 1e12}


def bench_ablation(w: int, n: int, d: int, grid: AblationGrid) -> dict:
    rng = np.random.default_rng(0)
    centre = rng.normal(size=d)
    bank = np.asarray(normalize(jnp.asarray(centre + 0.3 * rng.normal(size=(n, d)), jnp.float32)))
    windows = centre + 0.3 * rng.normal(size=(w, 3, d))
    windows[w // 2:] += 0.3 * rng.normal(size=(w - w // 2, 1, d))
    windows = np.asarray(normalize(jnp.asarray(windows, jnp.float32)))
    labels = np.r_[np.ones(w // 2), np.zeros(w - w // 2)]
    cats = np.where(labels > 0, -1, rng.integers(0, 4, size=w))
    names = ("beside", "held_above", "wrong_object", "premature_release")
    t0 = time.perf_counter()
    rows = run_ablation({"bench": (windows, bank)}, labels, cats, names, grid)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    rows = run_ablation({"bench": (windows, bank)}, labels, cats, names, grid)
    wall = time.perf_counter() - t0
    return {"windows": w, "references": n, "dim": d, "configurations": grid.size, "valid_rows": len(rows),
            "first_call_s": first, "seconds": wall, "configs_per_s": grid.size / wall,
            "best_auc": max(r["auc"] for r in rows)}
