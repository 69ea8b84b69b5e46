"""Success of the visual base policy against the number of demonstrations it imitates, as JSON and a plot.

    python scripts/data_efficiency.py --data data/demos --counts 25,50,100,196 --epochs 6 --out runs/data_eff

Each point trains `irr_jax.policies.train` on the first N training episodes (held-out session 4 selects the
checkpoint by validation loss, as for the full policy) with the same number of epochs over its own data scaled to
the same number of gradient steps as the largest N, then runs the 50 *validation* layouts (the evaluation layouts
are for the one final report). Writes OUT/data_efficiency.json and OUT/data_efficiency.png.
"""

from __future__ import annotations

import argparse
import json
import pathlib

from irr_jax.policies.train import TrainConfig, train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--counts", default="25,50,100,196", help="training episodes per point")
    ap.add_argument("--epochs", type=int, default=6, help="epochs of the largest point (others: same steps)")
    ap.add_argument("--out", default="runs/data_efficiency")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    counts = sorted(int(c) for c in args.counts.split(","))
    rows = []
    for n in counts:
        epochs = max(1, round(args.epochs * counts[-1] / n))
        summary = train(args.data, out / f"n{n}", TrainConfig(epochs=epochs, time_budget_s=0, max_episodes=n,
                                                              seed=args.seed))
        ev = summary["validation_eval"]
        rows.append({"train_episodes": summary["train_episodes"], "epochs": epochs,
                     "best_val_l1": summary["best_val_l1"], "success_rate": ev["success_rate"],
                     "wilson95": ev["wilson95"], "causes": ev["causes"], "train_wall_s": summary["train_wall_s"]})
        print(json.dumps(rows[-1]), flush=True)
    report = {"layouts": "validation", "points": rows}
    (out / "data_efficiency.json").write_text(json.dumps(report, indent=2))
    _plot(rows, out / "data_efficiency.png")
    print(json.dumps(report, indent=2))


def _plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r["train_episodes"] for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(x, [r["success_rate"] for r in rows], marker="o")
    ax.fill_between(x, [r["wilson95"][0] for r in rows], [r["wilson95"][1] for r in rows], alpha=0.2)
    ax.set(xscale="log", xlabel="demonstrations imitated", ylabel="success, 50 validation layouts", ylim=(0, 1))
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
