"""One compiled call per feature variant evaluates a whole grid of reward configurations.

Grid axes vectorized inside the call: reference-bank size (1 = single reference, or random subsets of the
bank, or all of it), k (eq. 3), tau (eq. 4) and the persistence window m (eq. 5). Feature variants (feature
source x pooling) change the embedding dimension, so they are the only Python loop.

Inputs per variant: outcome windows `windows [W, M, d]` (normalized embeddings of the M frames after each
attempt, oldest first), the task's successful-endpoint bank `bank [N, d]`, labels [W] (1 = verified success)
and failure categories [W] (int, -1 for successes). For each configuration the table gives AUC, FPR at the
target sensitivity (and that threshold), sensitivity at the target FPR, and the per-category FPR at the
target-sensitivity threshold.
"""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.rewards.knn import _sq_dists
from irr_jax.rewards.metrics import auc, fpr_at_sensitivity, per_category_fpr, sensitivity_at_fpr


@dataclasses.dataclass(frozen=True)
class AblationGrid:
    ks: tuple[int, ...] = (1, 3, 5, 10)
    taus: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4)
    ms: tuple[int, ...] = (1, 2, 3)
    bank_sizes: tuple[int, ...] = (1, 10, 0)  # 0 = the whole bank
    target_sensitivity: float = 0.9
    target_fpr: float = 0.02
    seed: int = 0  # which random subsets form the smaller banks

    @property
    def size(self) -> int:
        return len(self.ks) * len(self.taus) * len(self.ms) * len(self.bank_sizes)


def _bank_masks(n: int, sizes: tuple[int, ...], seed: int) -> np.ndarray:
    perm = np.random.default_rng(seed).permutation(n)
    masks = np.zeros((len(sizes), n), bool)
    for i, s in enumerate(sizes):
        masks[i, perm[: (n if s == 0 else min(s, n))]] = True
    return masks


def _grid_scores(windows, bank, masks, ks, taus, ms):
    """Persistence scores [B, K, T, Mv, W] for every configuration."""
    w, m_frames, d = windows.shape
    dist = _sq_dists(windows.reshape(-1, d), bank, None)  # [W*M, N]
    kmax = max(ks)
    frame = jnp.arange(m_frames)

    def per_bank(mask):
        neg, _ = jax.lax.top_k(jnp.where(mask[None], -dist, -jnp.inf), kmax)
        nearest = (-neg).reshape(w, m_frames, kmax)  # ascending distances
        mean_k = jnp.cumsum(nearest, axis=-1)[..., jnp.asarray(ks) - 1] / jnp.asarray(ks, jnp.float32)
        s = jnp.exp(-mean_k[..., None] / jnp.asarray(taus))  # [W, M, K, T]
        in_window = frame[None, :] >= (m_frames - jnp.asarray(ms))[:, None]  # [Mv, M]
        pers = jnp.min(jnp.where(in_window[None, :, :, None, None], s[:, None], jnp.inf), axis=2)  # [W,Mv,K,T]
        return jnp.transpose(pers, (2, 3, 1, 0))  # [K, T, Mv, W]

    return jax.vmap(per_bank)(masks)


def _evaluate(windows, bank, masks, labels, categories, *, ks, taus, ms, num_categories, t_sens, t_fpr):
    scores = _grid_scores(windows, bank, masks, ks, taus, ms)
    flat = scores.reshape(-1, scores.shape[-1])

    def metrics(s):
        fpr, eta = fpr_at_sensitivity(s, labels, t_sens)
        sens, _ = sensitivity_at_fpr(s, labels, t_fpr)
        return auc(s, labels), fpr, eta, sens, per_category_fpr(s, categories, eta, num_categories)

    return jax.vmap(metrics)(flat)


_evaluate_jit = jax.jit(_evaluate, static_argnames=("ks", "taus", "ms", "num_categories", "t_sens", "t_fpr"))


def run_ablation(variants: dict[str, tuple[np.ndarray, np.ndarray]], labels, categories,
                 category_names: tuple[str, ...], grid: AblationGrid = AblationGrid()) -> list[dict]:
    """Evaluate `grid` for every feature variant: {name: (windows [W, M, d], bank [N, d])} -> table rows."""
    labels = jnp.asarray(labels, bool)
    categories = jnp.asarray(categories, jnp.int32)
    if labels.ndim != 1 or categories.shape != labels.shape:
        raise ValueError(f"labels and categories must be 1-D of equal length, got {labels.shape}, {categories.shape}")
    if not bool(labels.any()) or bool(labels.all()):
        raise ValueError("the labeled set needs both successes and failures")
    rows = []
    for name, (windows, bank) in variants.items():
        windows, bank = jnp.asarray(windows, jnp.float32), jnp.asarray(bank, jnp.float32)
        if windows.ndim != 3 or windows.shape[0] != labels.shape[0]:
            raise ValueError(f"{name}: windows must be [W={labels.shape[0]}, M, d], got {windows.shape}")
        if bank.ndim != 2 or bank.shape[1] != windows.shape[2]:
            raise ValueError(f"{name}: bank must be [N, d={windows.shape[2]}], got {bank.shape}")
        if max(grid.ms) > windows.shape[1]:
            raise ValueError(f"{name}: m up to {max(grid.ms)} needs that many window frames, "
                             f"have {windows.shape[1]}")
        masks = _bank_masks(bank.shape[0], grid.bank_sizes, grid.seed)
        out = _evaluate_jit(windows, bank, jnp.asarray(masks), labels, categories, ks=grid.ks, taus=grid.taus,
                            ms=grid.ms, num_categories=len(category_names), t_sens=grid.target_sensitivity,
                            t_fpr=grid.target_fpr)
        a, fpr, eta, sens, cat = (np.asarray(x) for x in out)
        for i, (b, k, tau, m) in enumerate(itertools.product(masks.sum(1), grid.ks, grid.taus, grid.ms)):
            if k > b:  # k larger than the bank: not a valid configuration
                continue
            row = {"variant": name, "bank_size": int(b), "k": k, "tau": tau, "m": m, "auc": float(a[i]),
                   "fpr_at_sensitivity": float(fpr[i]), "eta_at_sensitivity": float(eta[i]),
                   "sensitivity_at_fpr": float(sens[i])}
            row.update({f"fpr[{c}]": float(cat[i, j]) for j, c in enumerate(category_names)})
            rows.append(row)
    return rows
