"""Reward ablation report: one compiled grid per feature variant -> CSV, Markdown, ROC and histogram PNGs.

    python scripts/reward_ablation.py --data outcomes.npz --out runs/ablation
    python scripts/reward_ablation.py --synthetic --out runs/ablation      # a generated labeled set

`outcomes.npz` holds, for each feature variant NAME (e.g. "fused/mean", "dinov2/grid2x2"), arrays
`NAME/windows` [W, M, d] (normalized window embeddings) and `NAME/bank` [N, d], plus `labels` [W] (1 = verified
success), `categories` [W] (int, -1 for successes) and `category_names` [C].
"""

from __future__ import annotations

import argparse
import csv
import pathlib

import numpy as np

from irr_jax.rewards import AblationGrid, normalize, run_ablation
from irr_jax.rewards.ablation import _bank_masks
from irr_jax.rewards.knn import knn_distance, persistence, score
from irr_jax.rewards.metrics import roc_curve


def synthetic(seed: int = 0, w: int = 400, d: int = 64):
    """Successes near the bank's modes; failures beside them, some with a transient match in one frame."""
    rng = np.random.default_rng(seed)
    modes = rng.normal(size=(4, d))
    bank = modes[rng.integers(0, 4, 200)] + 0.25 * rng.normal(size=(200, d))
    good = modes[rng.integers(0, 4, (w // 2, 1))] + 0.25 * rng.normal(size=(w // 2, 3, d))
    bad = modes[rng.integers(0, 4, (w // 2, 1))] + 0.25 * rng.normal(size=(w // 2, 3, d)) + 0.5 * rng.normal(
        size=(w // 2, 1, d))
    bad[: w // 6, -1] = modes[0]  # transient match on the last frame
    windows = np.concatenate([good, bad])
    labels = np.r_[np.ones(w // 2), np.zeros(w // 2)]
    cats = np.r_[-np.ones(w // 2, int), np.zeros(w // 6, int), np.ones(w // 2 - w // 6, int)]
    variants = {"synthetic/mean": (np.asarray(normalize(windows)), np.asarray(normalize(bank)))}
    return variants, labels, cats, ("transient_match", "beside_container")


def load(path: str):
    data = np.load(path, allow_pickle=False)
    names = sorted({k.rsplit("/", 1)[0] for k in data.files if k.endswith("/windows")})
    if not names:
        raise ValueError(f"{path}: no NAME/windows arrays")
    variants = {n: (data[f"{n}/windows"], data[f"{n}/bank"]) for n in names}
    return variants, data["labels"], data["categories"], tuple(str(c) for c in data["category_names"])


def write_tables(rows: list[dict], out: pathlib.Path) -> None:
    keys = list(rows[0])
    with open(out / "ablation.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r[k]) for k in keys) + " |" for r in sorted(rows, key=lambda r: -r["auc"])]
    (out / "ablation.md").write_text("\n".join(lines) + "\n")


def plot_best(rows, variants, labels, cats, names, grid: AblationGrid, out: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    best = max(rows, key=lambda r: r["auc"])
    windows, bank = variants[best["variant"]]
    masks = _bank_masks(bank.shape[0], grid.bank_sizes, grid.seed)  # the same subsets the grid used
    mask = masks[[int(mk.sum()) for mk in masks].index(best["bank_size"])]
    m = best["m"]
    d = np.asarray(knn_distance(np.asarray(windows[:, -m:], np.float32), np.asarray(bank, np.float32), best["k"],
                                mask))
    s = np.asarray(persistence(score(d, best["tau"])))
    fpr, tpr, _ = roc_curve(s, labels)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(fpr, tpr)
    ax[0].set(xlabel="false-positive rate", ylabel="sensitivity", title=f"ROC, AUC {best['auc']:.3f}")
    ax[1].hist(s[labels > 0], bins=30, alpha=0.6, label="success")
    for c, name in enumerate(names):
        ax[1].hist(s[cats == c], bins=30, alpha=0.6, label=name)
    ax[1].axvline(best["eta_at_sensitivity"], color="k", ls="--", label="eta @ target sensitivity")
    ax[1].set(xlabel="persistence score", title=f"{best['variant']} k={best['k']} tau={best['tau']} m={m}")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(out / "roc_hist.png", dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data")
    ap.add_argument("--synthetic", action="store_true")
    ap.add_argument("--out", default="runs/ablation")
    args = ap.parse_args()
    if not (args.data or args.synthetic):
        ap.error("give --data outcomes.npz or --synthetic")
    variants, labels, cats, names = synthetic() if args.synthetic else load(args.data)
    grid = AblationGrid(ks=(1, 3, 5, 10), taus=(0.05, 0.1, 0.2, 0.5, 1.0), ms=(1, 2, 3), bank_sizes=(1, 10, 0))
    rows = run_ablation(variants, labels, cats, names, grid)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_tables(rows, out)
    plot_best(rows, variants, labels, cats, names, grid, out)
    best = max(rows, key=lambda r: r["auc"])
    print(f"{len(rows)} configurations; best AUC {best['auc']:.3f} ({best['variant']}, k={best['k']}, "
          f"tau={best['tau']}, m={best['m']}, bank {best['bank_size']}); wrote {out}/ablation.csv, .md, roc_hist.png")


if __name__ == "__main__":
    main()
