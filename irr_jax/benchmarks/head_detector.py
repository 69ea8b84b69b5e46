"""The seed's second calibrated detector on the near-miss benchmark: a logistic `RewardHead` on φ's frozen
embeddings, trained on a labelled half of the windows and judged on the other half.

    irr-jax nearmiss --from data/nearmiss100_po --out runs/nm_head --policy assets/policies/visual_pi0 \\
        --bank positive=runs/banks/pi0_g4_po --reward-head grid4x4

Every window frame is embedded by φ (the pooling given); one head per task id (task 2's two targets are two heads:
a logistic head is linear in z and cannot condition on the task otherwise) is fitted on every frame of the
training windows (features standardised by the training frames), each frame labelled with its window's verified
success; a window's score is the head's lowest frame probability (eq. 5's persistence: every frame must look like
success). The split is by window, every other window of each category in a seeded order; the threshold is
`threshold_calibrated` (90 % sensitivity) on the training half's out-of-fold scores (5 folds), so the labels used
are exactly the training windows'. Reported on the held-out half: per
category FPR (Wilson) and sensitivity, and the AUC over all held-out windows. Tasks whose training half lacks a
success or a failure get no head (their windows are left out, and named)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.rewards.calibration import RewardHead, threshold_calibrated
from irr_jax.rewards.demo_bank import embed_images
from irr_jax.rewards.metrics import auc
from irr_jax.stats import wilson_interval


def split_windows(n: int, seed: int, category_index: int) -> np.ndarray:
    """bool [n]: True for the training half (every other window of a seeded permutation)."""
    order = np.random.default_rng([seed, category_index]).permutation(n)
    train = np.zeros(n, bool)
    train[order[::2]] = True
    return train


def _fit(z: np.ndarray, y: np.ndarray, seed: int, steps: int, l2: float):
    """A RewardHead on windows' frames z [n, m, d] (each labelled with its window's y), on features standardised by
    these frames' mean and std; returns windows -> the lowest frame probability [n]."""
    _, m, d = z.shape
    flat = z.reshape(-1, d)
    mu, sd = flat.mean(0), flat.std(0) + 1e-6
    head = RewardHead.fit((flat - mu) / sd, np.repeat(y, m), jax.random.PRNGKey(seed), steps=steps, l2=l2)
    return lambda q: np.asarray(jnp.min(head(jnp.asarray((q - mu) / sd)), axis=1))


def reward_head_detector(windows: dict[str, dict], phi, pooling: str = "grid4x4", seed: int = 0,
                         target_sensitivity: float = 0.9, batch: int = 64, n_folds: int = 5, steps: int = 3000,
                         l2: float = 1e-2) -> dict:
    """Fit and judge per-task RewardHeads on `windows` (generate()/read_dataset() layout); see the module docstring."""
    z, y, task, cat, train = [], [], [], [], []
    names = list(windows)
    for ci, w in enumerate(windows.values()):
        imgs = np.asarray(w["images"])
        n, m = imgs.shape[:2]
        z.append(embed_images(phi, imgs.reshape(n * m, *imgs.shape[2:]), pooling, batch).reshape(n, m, -1))
        y.append(np.asarray(w["success"], bool))
        task.append(np.asarray(w["task_id"], int))
        cat.append(np.full(n, ci))
        train.append(split_windows(n, seed, ci))
    z, y, task, cat, train = (np.concatenate(a) for a in (z, y, task, cat, train))
    score = np.full(len(y), np.nan, np.float32)
    heads, skipped, labels_used = {}, [], 0
    for t in np.unique(task):
        fit = np.flatnonzero(train & (task == t))
        if not (y[fit].any() and (~y[fit]).any()):
            skipped.append(int(t))
            continue
        # eta from out-of-fold scores of the training half (in-sample scores of a head that fits its data perfectly
        # say nothing about new windows), then the head refitted on the whole training half
        folds = np.random.default_rng([seed, int(t)]).permutation(len(fit)) % n_folds
        oof = np.zeros(len(fit), np.float32)
        for f in range(n_folds):
            head = _fit(z[fit[folds != f]], y[fit[folds != f]], seed + int(t), steps, l2)
            oof[folds == f] = head(z[fit[folds == f]])
        th = threshold_calibrated(oof, y[fit], target_sensitivity)
        head = _fit(z[fit], y[fit], seed + int(t), steps, l2)
        sel = task == t
        score[sel] = head(z[sel])
        heads[int(t)] = {"eta": th.eta, "training_windows": int(len(fit)), "cv_sensitivity": th.sensitivity,
                         "cv_fpr": th.false_positive_rate}
        labels_used += int(len(fit))
    test = ~train & np.isfinite(score)
    eta = np.array([heads.get(int(t), {"eta": np.inf})["eta"] for t in task])
    acc = score >= eta
    out = {"pooling": pooling, "seed": seed, "labels_used": labels_used, "l2": l2, "steps": steps, "tasks": heads,
           "tasks_without_head": skipped, "categories": {}}
    for ci, c in enumerate(names):
        s = test & (cat == ci)
        fails, succ = s & ~y, s & y
        row = {"test_windows": int(s.sum()), "successes": int(succ.sum()), "accepted": int((acc & s).sum())}
        row["fpr"] = float(acc[fails].mean()) if fails.any() else None
        row["fpr_wilson95"] = list(wilson_interval(int(acc[fails].sum()), int(fails.sum()))) if fails.any() else None
        row["sensitivity"] = float(acc[succ].mean()) if succ.any() else None
        out["categories"][c] = row
    yt = y[test]
    out["auc"] = float(auc(jnp.asarray(score[test]), jnp.asarray(yt))) if 0 < yt.sum() < len(yt) else None
    return out
