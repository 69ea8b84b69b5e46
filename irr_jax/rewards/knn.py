"""The IRR reward equations of the seed paper (section 4.1-4.2), jitted and batched.

    z      = normalize(features, eps)                      # eq. 1   [..., d]  (irr_jax.encoders.embedding)
    d_g(z) = knn_distance(z, bank, k, mask)                # eq. 3   [...]      mean squared L2 to k nearest
    s_g(z) = score(d, tau)                                 # eq. 4   [...]      exp(-d / tau), in (0, 1]
    s_pers = persistence(scores, axis=-1)                  # eq. 5   min over the m window frames
    r_T    = terminal_reward(window_z, valid, bank, k, tau)  # eq. 5  q_T * s_pers

Distances use z and bank rows as given (normalize them with eq. 1 first, as IRR does). Matrix products run at
`jax.lax.Precision.HIGHEST`, and the k selected distances are recomputed exactly as sum((z - u)^2), so the
result matches a float64 reference to float32 rounding.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.encoders.embedding import normalize  # eq. 1 lives with the encoder that makes z

__all__ = ["knn_distance", "knn_indices", "normalize", "persistence", "score", "terminal_reward"]

_HI = jax.lax.Precision.HIGHEST


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _check(z, bank, k, mask):
    if bank.ndim != 2:
        raise ValueError(f"bank must be [N, d], got shape {bank.shape}")
    if bank.shape[0] == 0:
        raise ValueError("bank is empty (N = 0)")
    if z.shape[-1] != bank.shape[-1]:
        raise ValueError(f"dimension mismatch: queries have d={z.shape[-1]}, bank has d={bank.shape[-1]}")
    if not isinstance(k, int) or k < 1:
        raise ValueError(f"k must be a positive int, got {k!r}")
    if mask is not None:
        if mask.shape != (bank.shape[0],):
            raise ValueError(f"mask must have shape ({bank.shape[0]},), got {mask.shape}")
        if _concrete(mask):
            valid = int(np.asarray(mask).sum())
            if valid == 0:
                raise ValueError("bank has no valid rows (mask is all False)")
            if k > valid:
                raise ValueError(f"k={k} is larger than the number of valid references ({valid})")
    elif k > bank.shape[0]:
        raise ValueError(f"k={k} is larger than the number of references ({bank.shape[0]})")


def _sq_dists(z: jax.Array, bank: jax.Array, mask: jax.Array | None) -> jax.Array:
    """[Q, d] x [N, d] -> [Q, N] squared distances (expanded form), +inf on masked rows."""
    zz = jnp.sum(z * z, axis=-1, keepdims=True)
    uu = jnp.sum(bank * bank, axis=-1)
    d = jnp.maximum(zz + uu[None] - 2.0 * jnp.matmul(z, bank.T, precision=_HI), 0.0)
    if mask is not None:
        d = jnp.where(mask[None], d, jnp.inf)
    return d


def knn_indices(z: jax.Array, bank: jax.Array, k: int, mask: jax.Array | None = None,
                chunk_size: int | None = None) -> jax.Array:
    """Indices [..., k] of the k nearest valid bank rows of each query (nearest first)."""
    lead = z.shape[:-1]
    q = z.reshape(-1, z.shape[-1])
    n = bank.shape[0]
    if chunk_size is None or chunk_size >= n:
        _, idx = jax.lax.top_k(-_sq_dists(q, bank, mask), k)
        return idx.reshape(*lead, k)
    pad = (-n) % chunk_size
    b = jnp.pad(bank, ((0, pad), (0, 0)))
    m = jnp.pad(jnp.ones(n, bool) if mask is None else mask, (0, pad))
    b = b.reshape(-1, chunk_size, bank.shape[1])
    m = m.reshape(-1, chunk_size)
    kk = min(k, chunk_size)

    def body(carry, inp):
        best_d, best_i = carry
        bc, mc, off = inp
        neg, i = jax.lax.top_k(-_sq_dists(q, bc, mc), kk)
        cand_d = jnp.concatenate([best_d, -neg], axis=1)
        cand_i = jnp.concatenate([best_i, i + off], axis=1)
        neg_best, sel = jax.lax.top_k(-cand_d, k)
        return (-neg_best, jnp.take_along_axis(cand_i, sel, axis=1)), None

    init = (jnp.full((q.shape[0], k), jnp.inf), jnp.zeros((q.shape[0], k), jnp.int32))
    offs = jnp.arange(b.shape[0], dtype=jnp.int32) * chunk_size
    (_, idx), _ = jax.lax.scan(body, init, (b, m, offs))
    return idx.reshape(*lead, k)


def knn_distance(z: jax.Array, bank: jax.Array, k: int, mask: jax.Array | None = None,
                 chunk_size: int | None = None) -> jax.Array:
    """Eq. 3: d_g(z) = (1/k) sum over the k nearest valid references u of ||z - u||_2^2.

    Args:
      z: queries [..., d] (any leading shape).
      bank: references [N, d].
      k: neighbours, 1 <= k <= number of valid rows.
      mask: optional bool [N], True for valid rows (padding of per-task banks).
      chunk_size: process the bank in chunks of this many rows (bounded memory for large N); exact.
    Returns:
      [...] mean squared distance. Queries with a NaN component give NaN.
    """
    _check(z, bank, k, mask)
    idx = knn_indices(z, bank, k, mask, chunk_size)
    nearest = bank[idx]  # [..., k, d]
    d = jnp.sum((z[..., None, :] - nearest) ** 2, axis=-1)  # exact recomputation
    if mask is not None:
        d = jnp.where(mask[idx], d, jnp.inf)  # only if k exceeded the valid rows (traced mask)
    return jnp.mean(d, axis=-1)


def score(d: jax.Array, tau: float | jax.Array) -> jax.Array:
    """Eq. 4: s_g(z) = exp(-d_g(z) / tau_g), tau > 0 (same distance scale as d). In (0, 1]."""
    if _concrete(tau) and np.any(np.asarray(tau) <= 0):
        raise ValueError(f"tau must be > 0, got {tau}")
    return jnp.exp(-d / tau)


def persistence(scores: jax.Array, axis: int = -1) -> jax.Array:
    """Eq. 5: s_pers = min over the m frames of the observation window (m = size of `axis`)."""
    return jnp.min(scores, axis=axis)


def terminal_reward(window_embeddings: jax.Array, valid: jax.Array, bank: jax.Array, k: int,
                    tau: float | jax.Array, mask: jax.Array | None = None,
                    aborted: jax.Array | None = None) -> jax.Array:
    """Eq. 5: r_T = q_T * s_pers over the window (r_t = 0 for t < T is the caller's).

    Args:
      window_embeddings: [..., m, d] normalized embeddings of the m frames after the attempt.
      valid: bool [..., m]: the frame exists and is fresh (not missing or stale).
      bank, k, tau, mask: as in `knn_distance` / `score` (the task's bank).
      aborted: optional bool [...]: the attempt was protocol-invalid or safety-aborted.
    Returns:
      [...] reward in [0, 1]; q_T = 0 (reward 0) when any frame is missing, stale or non-finite, or the attempt
      was aborted.
    """
    if valid.shape != window_embeddings.shape[:-1]:
        raise ValueError(f"valid must have shape {window_embeddings.shape[:-1]}, got {valid.shape}")
    finite = jnp.all(jnp.isfinite(window_embeddings), axis=-1)
    q = jnp.all(valid & finite, axis=-1)
    if aborted is not None:
        q = q & ~aborted
    safe = jnp.where(finite[..., None], window_embeddings, 0.0)
    s = persistence(score(knn_distance(safe, bank, k, mask), tau), axis=-1)
    return jnp.where(q, s, 0.0)


def success_decision(r_T: jax.Array, eta: float | jax.Array) -> jax.Array:
    """Eq. 6: y-hat = 1[r_T >= eta], as float32. r_T = 0 (an aborted attempt or an invalid window, eq. 5's q_T = 0)
    is never accepted, whatever eta (eta = 0 included)."""
    return ((r_T >= eta) & (r_T > 0)).astype(jnp.float32)
