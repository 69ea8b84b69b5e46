"""Success of the visual base policy against the number of demonstrations it imitates, as JSON and a plot.

    python scripts/data_efficiency.py --data data/demos10 --val-sessions 9 --counts 25,50,100,245 --steps 3000 \
        --out runs/data_eff

Each point trains `irr_jax.imitation.train` (the default recipe, or the flags') on the first N training episodes
(the held-out sessions select the checkpoint by validation loss, as for the full policy) for the same number of
gradient steps, about 10 validation passes each, then runs the 50 *validation* layouts (the evaluation layouts are
for the one final report). Writes OUT/data_efficiency.json and OUT/data_efficiency.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

from irr_jax.imitation.train import TrainConfig, split, train
from irr_jax.policies.visual import VisualPolicyConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--counts", default="25,50,100,245", help="training episodes per point")
    ap.add_argument("--steps", type=int, default=3000, help="gradient steps per point")
    ap.add_argument("--val-sessions", default="4")
    ap.add_argument("--batch", type=int, default=TrainConfig.batch_size)
    ap.add_argument("--lr", type=float, default=TrainConfig.learning_rate)
    ap.add_argument("--encoder", default=VisualPolicyConfig.encoder)
    ap.add_argument("--token-dim", type=int, default=VisualPolicyConfig.token_dim)
    ap.add_argument("--keypoints", type=int, default=VisualPolicyConfig.keypoints)
    ap.add_argument("--stem-keypoints", type=int, default=VisualPolicyConfig.stem_keypoints)
    ap.add_argument("--out", default="runs/data_efficiency")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    counts = sorted(int(c) for c in args.counts.split(","))
    pcfg = VisualPolicyConfig(encoder=args.encoder, token_dim=args.token_dim, keypoints=args.keypoints,
                              stem_keypoints=args.stem_keypoints)
    from irr_jax.data import DemoDataset

    ds = DemoDataset(args.data)
    rows = []
    for n in counts:
        cfg = TrainConfig(epochs=1, time_budget_s=0, max_episodes=n, seed=args.seed, batch_size=args.batch,
                          learning_rate=args.lr, val_sessions=tuple(int(v) for v in args.val_sessions.split(",")))
        train_eps, _ = split(ds, cfg)  # the episodes `train` will use
        frames = sum(ds.episodes[e]["length"] for e in train_eps)  # an upper bound on the acting rows
        epochs = max(1, round(args.steps * args.batch / frames))
        cfg = dataclasses.replace(cfg, epochs=epochs, val_every=max(1, epochs // 10))
        summary = train(ds, out / f"n{n}", cfg, pcfg, progress=False)
        ev = summary["validation_eval"]
        rows.append({"train_episodes": summary["train_episodes"], "epochs": epochs, "train_frames":
                     summary["train_frames"], "steps": epochs * (summary["train_frames"] // args.batch),
                     "best_val_l1": summary["best_val_l1"], "success_rate": ev["success_rate"],
                     "wilson95": ev["wilson95"], "causes": ev["causes"], "train_wall_s": summary["train_wall_s"]})
        print(json.dumps(rows[-1]), flush=True)
    report = {"layouts": "validation", "data": args.data, "recipe": dataclasses.asdict(pcfg), "points": rows}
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
