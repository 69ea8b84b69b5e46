"""Choosing tau_g and eta_g (paper section 4.3), each rule recorded with how many labels it used.

- `select_tau`: tau_g = quantile_q(d_LOO) / ln 2, where d_LOO are leave-one-out kNN distances (eq. 3) among the
  bank's own entries. With q = 0.5 the median bank entry scores exactly 0.5 (eq. 4). Positive-only: no labels.
- `threshold_positive_only`: the eta that accepts a desired fraction of held-out successes (eq. 6's y-hat).
- `threshold_calibrated`: sweep candidate eta on a labeled development set; the highest eta whose sensitivity
  still reaches the target (so false positives are minimal among those).
- `threshold_unsupervised`: Otsu's split of the base policy's own *unlabelled* attempts' scores (a rule beyond the
  paper's two: no labels, but the policy's own distribution instead of the demonstrations').
- `RewardHead`: logistic regression on frozen embeddings, trained with optax: the second calibrated variant.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax

from irr_jax.rewards.knn import _sq_dists


@dataclasses.dataclass(frozen=True)
class Threshold:
    eta: float
    rule: str
    labels_used: int  # labeled outcomes consumed (successes + failures); 0 for positive-only
    sensitivity: float  # on the data it was chosen from
    false_positive_rate: float | None  # on the data it was chosen from (None without negatives)


def loo_distances(bank: jax.Array, k: int, mask: jax.Array | None = None, groups=None) -> jax.Array:
    """Leave-one-out eq. 3 distance of each valid bank row to its k nearest *other* valid rows. [N].

    groups [N] (e.g. collection sessions): leave the row's whole group out, so the distance is to references of
    other groups only (what a new session's endpoint meets)."""
    n = bank.shape[0]
    valid = jnp.ones(n, bool) if mask is None else mask
    left_out = jnp.eye(n, dtype=bool)
    if groups is not None:
        g = np.asarray(groups).astype(str)
        if g.shape != (n,):
            raise ValueError(f"groups must have shape ({n},), got {g.shape}")
        left_out = jnp.asarray(g[:, None] == g[None, :])
    others = np.asarray(valid[None, :] & ~left_out).sum(1)[np.asarray(valid)]
    if others.size == 0 or others.min() < k:
        raise ValueError(f"leave-one-out needs at least k={k} other valid references per row, the fewest is "
                         f"{int(others.min()) if others.size else 0}")
    d = _sq_dists(bank, bank, valid)
    d = jnp.where(left_out, jnp.inf, d)
    neg, _ = jax.lax.top_k(-d, k)
    return jnp.where(valid, jnp.mean(-neg, axis=-1), jnp.nan)


def select_tau(bank: jax.Array, k: int, mask: jax.Array | None = None, quantile: float = 0.5, groups=None) -> float:
    """tau = quantile(d_LOO) / ln 2: the bank entry at that quantile scores 0.5 under eq. 4 (groups: see
    `loo_distances`)."""
    if not 0 < quantile < 1:
        raise ValueError(f"quantile must be in (0, 1), got {quantile}")
    d = np.asarray(loo_distances(bank, k, mask, groups))
    tau = float(np.nanquantile(d, quantile) / math.log(2.0))
    if not tau > 0:
        raise ValueError(f"degenerate bank: leave-one-out distances give tau={tau} (duplicate references?)")
    return tau


def threshold_positive_only(success_scores, acceptance: float = 0.9) -> Threshold:
    """eta such that a fraction `acceptance` of held-out successes has s >= eta (no failure labels)."""
    s = np.sort(np.asarray(success_scores, np.float64))[::-1]
    if s.size == 0:
        raise ValueError("need at least one held-out success score")
    if not 0 < acceptance <= 1:
        raise ValueError(f"acceptance must be in (0, 1], got {acceptance}")
    eta = float(s[max(0, math.ceil(acceptance * s.size) - 1)])
    return Threshold(eta, f"positive_only(acceptance={acceptance})", 0, float(np.mean(s >= eta)), None)


def threshold_calibrated(scores, labels, target_sensitivity: float = 0.9) -> Threshold:
    """Highest candidate eta (the observed scores) whose sensitivity on the labeled set >= target."""
    s = np.asarray(scores, np.float64)
    y = np.asarray(labels).astype(bool)
    if s.shape != y.shape or s.ndim != 1:
        raise ValueError(f"scores and labels must be 1-D of equal length, got {s.shape} and {y.shape}")
    if not y.any() or y.all():
        raise ValueError("calibration needs both labeled successes and failures")
    best = None
    for eta in np.unique(s)[::-1]:  # descending: the first that reaches the target is the highest
        sens = np.mean(s[y] >= eta)
        if sens >= target_sensitivity:
            best = eta
            break
    if best is None:  # unreachable in practice: the lowest score accepts everything
        best = float(s.min())
    return Threshold(float(best), f"calibrated(target_sensitivity={target_sensitivity})", int(s.size),
                     float(np.mean(s[y] >= best)), float(np.mean(s[~y] >= best)))


def threshold_unsupervised(scores, min_scored: int = 10) -> Threshold:
    """eta from a policy's own unlabelled attempts: Otsu's threshold over the scores above 0 (r_T = 0 is an attempt
    the gate or an abort already rejected), the cut that maximises the between-class variance of the two groups.

    Positive-only eta comes from demonstration endpoints; a policy whose successes end differently (e.g. its gripper
    left over the container) scores them near that eta. When its attempts' scores form two groups, this eta sits
    between them. Exact over the sorted scores, no histogram. Uses no label: sensitivity is unknown (NaN)."""
    s = np.asarray(scores, np.float64)
    if s.ndim != 1 or not np.all(np.isfinite(s)):
        raise ValueError(f"scores must be a finite 1-D array, got shape {s.shape}")
    pos = np.sort(s[s > 0])
    if pos.size < min_scored:
        raise ValueError(f"an unsupervised eta needs at least {min_scored} attempts scored above 0, got {pos.size}")
    if pos[0] == pos[-1]:
        raise ValueError(f"every scored attempt has the same score ({pos[0]}): no two groups to split")
    n = pos.size
    csum = np.cumsum(pos)
    i = np.arange(1, n)  # split after the i-th smallest: [0, i) low, [i, n) high
    w0, w1 = i / n, (n - i) / n
    m0, m1 = csum[i - 1] / i, (csum[-1] - csum[i - 1]) / (n - i)
    between = w0 * w1 * (m0 - m1) ** 2
    between[pos[i] == pos[i - 1]] = -1.0  # a cut must fall between distinct scores
    j = int(np.argmax(between)) + 1
    eta = float(pos[j])  # the lowest score of the high group: y-hat = [r_T >= eta] accepts exactly that group
    return Threshold(eta, f"unsupervised(otsu, n={n})", 0, float("nan"), None)


@dataclasses.dataclass(frozen=True)
class RewardHead:
    """Logistic reward head p(success | z) = sigmoid(w . z + b) on frozen embeddings."""

    w: np.ndarray
    b: float
    labels_used: int

    @staticmethod
    def fit(z, labels, rng: jax.Array, steps: int = 500, lr: float = 0.05, l2: float = 1e-3) -> RewardHead:
        z = jnp.asarray(z, jnp.float32)
        y = jnp.asarray(labels, jnp.float32)
        if z.ndim != 2 or y.shape != (z.shape[0],):
            raise ValueError(f"z must be [n, d] and labels [n], got {z.shape} and {y.shape}")
        params = {"w": 0.01 * jax.random.normal(rng, (z.shape[1],)), "b": jnp.zeros(())}
        opt = optax.adam(lr)

        def loss(p):
            logits = z @ p["w"] + p["b"]
            return jnp.mean(optax.sigmoid_binary_cross_entropy(logits, y)) + l2 * jnp.sum(p["w"] ** 2)

        @jax.jit
        def train(p, state):
            def step(carry, _):
                p, state = carry
                g = jax.grad(loss)(p)
                updates, state = opt.update(g, state, p)
                return (optax.apply_updates(p, updates), state), None

            return jax.lax.scan(step, (p, state), None, length=steps)[0]

        params, _ = train(params, opt.init(params))
        return RewardHead(np.asarray(params["w"]), float(params["b"]), int(y.shape[0]))

    def __call__(self, z: jax.Array) -> jax.Array:
        """Success probability [...] for embeddings [..., d]."""
        return jax.nn.sigmoid(jnp.asarray(z) @ self.w + self.b)
