"""Detection metrics of the seed's table 2, in JAX (jittable, vmappable over reward configurations).

Labels y: 1 = verified success. Predictions y-hat = (score >= eta). Scores with ties are handled exactly:
AUC uses average ranks (the Mann-Whitney statistic, ties count one half).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.stats import bootstrap_interval, wilson_interval

__all__ = ["acceptance", "auc", "auc_by_task", "auc_interval", "bootstrap_interval", "confusion", "fpr_at_sensitivity",
           "per_category_fpr", "roc_curve", "sensitivity_at_fpr", "wilson_interval"]


def confusion(scores: jax.Array, labels: jax.Array, eta: jax.Array) -> dict[str, jax.Array]:
    """False-positive rate Pr(y-hat=1 | y=0), sensitivity Pr(y-hat=1 | y=1), precision."""
    y = labels.astype(bool)
    pred = scores >= eta
    tp = jnp.sum(pred & y)
    fp = jnp.sum(pred & ~y)
    return {"fpr": fp / jnp.maximum(jnp.sum(~y), 1), "sensitivity": tp / jnp.maximum(jnp.sum(y), 1),
            "precision": jnp.where(tp + fp > 0, tp / jnp.maximum(tp + fp, 1), jnp.nan)}


def auc(scores: jax.Array, labels: jax.Array) -> jax.Array:
    """Area under the ROC curve = Pr(s_pos > s_neg) + 0.5 Pr(s_pos = s_neg), from average ranks."""
    y = labels.astype(bool)
    s = jnp.sort(scores)
    lo = jnp.searchsorted(s, scores, side="left")
    hi = jnp.searchsorted(s, scores, side="right")
    rank = (lo + hi + 1) / 2.0  # 1-based average rank
    n_pos = jnp.sum(y)
    n_neg = y.shape[0] - n_pos
    u = jnp.sum(jnp.where(y, rank, 0.0)) - n_pos * (n_pos + 1) / 2.0
    return u / jnp.maximum(n_pos * n_neg, 1)


def fpr_at_sensitivity(scores: jax.Array, labels: jax.Array, target: float) -> tuple[jax.Array, jax.Array]:
    """(FPR, eta) at the highest eta whose sensitivity >= target."""
    y = labels.astype(bool)
    n_pos = jnp.sum(y)
    pos_desc = jnp.sort(jnp.where(y, scores, -jnp.inf))[::-1]
    need = jnp.clip(jnp.ceil(target * n_pos).astype(jnp.int32) - 1, 0, scores.shape[0] - 1)
    eta = pos_desc[need]
    return confusion(scores, labels, eta)["fpr"], eta


def sensitivity_at_fpr(scores: jax.Array, labels: jax.Array, target: float) -> tuple[jax.Array, jax.Array]:
    """(sensitivity, eta) at the lowest eta whose FPR <= target (strictly above the allowed negatives)."""
    y = labels.astype(bool)
    n_neg = jnp.sum(~y)
    neg_desc = jnp.sort(jnp.where(y, -jnp.inf, scores))[::-1]
    allowed = jnp.floor(target * n_neg).astype(jnp.int32)
    bar = neg_desc[jnp.clip(allowed, 0, scores.shape[0] - 1)]  # the first negative that must be rejected
    eta = jnp.nextafter(bar, jnp.inf)
    return confusion(scores, labels, eta)["sensitivity"], eta


def per_category_fpr(scores: jax.Array, categories: jax.Array, eta: jax.Array, num_categories: int) -> jax.Array:
    """FPR per failure category [C]; categories int [W] with -1 for successes (NaN where a category is empty)."""
    onehot = jax.nn.one_hot(categories, num_categories)  # -1 -> all zeros
    accepted = (scores >= eta).astype(jnp.float32)
    counts = jnp.sum(onehot, axis=0)
    return jnp.where(counts > 0, accepted @ onehot / jnp.maximum(counts, 1), jnp.nan)


def roc_curve(scores, labels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(fpr, tpr, thresholds) over every distinct score, descending thresholds (host side, for plots)."""
    s = np.asarray(scores, np.float64)
    y = np.asarray(labels).astype(bool)
    th = np.unique(s)[::-1]
    tpr = np.array([np.mean(s[y] >= t) for t in th]) if y.any() else np.zeros(len(th))
    fpr = np.array([np.mean(s[~y] >= t) for t in th]) if (~y).any() else np.zeros(len(th))
    return np.r_[0.0, fpr], np.r_[0.0, tpr], np.r_[np.inf, th]


def summary(scores, labels, eta: float) -> dict:
    """Host-side report of eq. 6's decision [score >= eta] on labelled windows: `acceptance`'s rates and AUC."""
    s = np.asarray(scores, np.float64)
    return {"eta": float(eta), "auc": float(auc(jnp.asarray(s), jnp.asarray(labels, bool))),
            **acceptance(s >= eta, labels)}


def auc_by_task(scores: np.ndarray, success: np.ndarray, task_id: np.ndarray) -> dict:
    """{task id: AUC of the scores over that task's windows} where the task has both outcomes (a detector's ranking
    within one task; pooled over tasks it also mixes the tasks' score scales)."""
    out = {}
    for t in np.unique(task_id):
        sel = task_id == t
        y = success[sel].astype(bool)
        if 0 < y.sum() < len(y):
            out[int(t)] = float(auc(jnp.asarray(scores[sel]), jnp.asarray(y)))
    return out


_resampled_auc = jax.jit(jax.vmap(auc))  # [B, n] each -> [B]: one compile per shape


def auc_interval(scores, success, seed: int = 0, n_boot: int = 1000, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the AUC over windows resampled with replacement (one compiled call for all
    n_boot resamples; a resample with one outcome only counts as NaN and is left out)."""
    r, y = jnp.asarray(scores, jnp.float32), jnp.asarray(success, bool)
    if r.shape != y.shape or r.ndim != 1 or len(r) < 2:
        raise ValueError(f"scores and success must be [n] each with n >= 2, got {r.shape} and {y.shape}")
    idx = jax.random.randint(jax.random.PRNGKey(seed), (n_boot, len(r)), 0, len(r))
    yb = y[idx]
    both = np.asarray(jnp.any(yb, axis=1) & ~jnp.all(yb, axis=1))
    a = np.where(both, np.asarray(_resampled_auc(r[idx], yb)), np.nan)
    lo, hi = np.nanquantile(a, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def acceptance(accepted: np.ndarray, success: np.ndarray) -> dict:
    """Host side, one detector's decisions on labelled windows: how many it accepted, FPR (accepted failures /
    failures), sensitivity (accepted successes / successes) and precision (successes among the accepted), each with
    its Wilson 95 % interval; a rate is None where its denominator is empty (no failure, success or acceptance)."""
    acc, y = np.asarray(accepted, bool), np.asarray(success, bool)
    if acc.shape != y.shape:
        raise ValueError(f"acceptance: accepted has shape {acc.shape}, success {y.shape}; they must match")
    out = {"accepted": int(acc.sum())}
    for name, sel, hit in (("fpr", ~y, acc), ("sensitivity", y, acc), ("precision", acc, y)):
        n, k = int(sel.sum()), int((sel & hit).sum())
        out[name] = k / n if n else None
        out[name + "_wilson95"] = list(wilson_interval(k, n)) if n else None
    return out
