"""The visual base policy end to end in one process: collect the demos, train pi_0 on them, evaluate, as JSON.

    python scripts/pi0_pipeline.py --out runs/pi0                                         # the CPU defaults
    python scripts/pi0_pipeline.py --out $OUT --image-size 128 --encoder vit_cell128_p8 --token-dim 8 \\
        --batch 256 --lr 1e-3 --epochs 100 --time-budget 220 --final-eval                 # one GPU
    python scripts/pi0_pipeline.py ... --counts 25,50,100 --time-budget 60                # data efficiency
    python scripts/pi0_pipeline.py --out runs/pi0_curve --data data/demos --wrist-data data/demos_wrist \
        --counts 25,50,100,195 --steps 3272                                               # recorded demos, two views
    python scripts/pi0_pipeline.py --out $OUT/pi0bb --both-cameras --perturb-rate 0.04 --backbone runs/bb/backbone \
        --encoder vit_cell96_p12_medium --relative-perception --relative-control --control-noise 0.007 \
        --gripper-weight 20 --eval-splits validation100,evaluation200     # the 245 demos alone, from a backbone

The demonstrations are collected into memory (`irr_jax.data.collect.collect_in_memory`: the same seeded sessions as
`irr-jax demos`, without the dataset files, so it runs where pyarrow and PyAV are not installed;
`--write-dataset DIR` also writes them in the LeRobot layout), then `irr_jax.imitation.train` trains on the training
sessions and selects by the held-out session's validation loss. Each count in `--counts` trains on the first N
training episodes (the full set when absent) and is evaluated on the 50 validation layouts; the full set also once
on the 50 evaluation layouts with `--final-eval`. `--data DIR` trains on a recorded dataset instead of collecting
(`--wrist-data DIR`: the same episodes seen by the wrist camera, for a two-view policy). Prints the timings the
visual policy's targets name (collect, train, 50-layout evaluation) and the results as one JSON object (also
OUT/pipeline.json).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import jax

from irr_jax.cli_support import run_json
from irr_jax.data.collect import CollectConfig, collect_in_memory, dataset_writer
from irr_jax.imitation.train import TrainConfig, evaluate_policy, split, train
from irr_jax.policies.visual import VisualPolicy, VisualPolicyConfig


def pipeline(args) -> dict:
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pcfg = VisualPolicyConfig(encoder=args.encoder, token_dim=args.token_dim, keypoints=args.keypoints,
                              stem_keypoints=args.stem_keypoints,
                              wrist=args.wrist_data is not None or args.both_cameras,
                              relative_perception=args.relative_perception, relative_control=args.relative_control)
    if pcfg.image_size != args.image_size:
        raise ValueError(f"--image-size {args.image_size} but encoder {args.encoder} takes {pcfg.image_size} px")
    from irr_jax.data.perturbation import PerturbationConfig

    ccfg = CollectConfig(sessions=args.sessions, per_session=args.per_session, image_size=args.image_size,
                         seed=args.data_seed, both_cameras=args.both_cameras,
                         perturbation=PerturbationConfig(rate=args.perturb_rate))
    report = {"device": str(jax.devices()[0].device_kind), "backend": jax.default_backend(),
              "collect_config": {"sessions": ccfg.sessions, "per_session": ccfg.per_session,
                                 "image_size": ccfg.image_size, "seed": ccfg.seed,
                                 "both_cameras": ccfg.both_cameras, "perturb_rate": args.perturb_rate},
              "policy_config": dataclasses.asdict(pcfg)}
    if args.data:
        from irr_jax.data import DemoDataset

        demos = DemoDataset(args.data)
        report["collect"] = {"dataset": args.data, "wrist_dataset": args.wrist_data,
                             "episodes": demos.num_episodes}
        report.pop("collect_config")
    elif args.wrist_data:
        raise ValueError("--wrist-data pairs a recorded dataset (--data); in-memory collection has one camera")
    else:
        demos, report["collect"] = collect_in_memory(ccfg, progress=args.progress)
    if args.write_dataset and not args.data:
        t0 = time.perf_counter()
        with dataset_writer(ccfg, args.write_dataset) as writer:  # the same files and metadata as collect's
            for rec in demos.records:
                writer.add_episode(rec)
        report["collect"]["write_dataset_s"] = time.perf_counter() - t0
    tcfg = TrainConfig(epochs=args.epochs, time_budget_s=args.time_budget, batch_size=args.batch,
                       learning_rate=args.lr, seed=args.seed, gripper_weight=args.gripper_weight,
                       control_noise_m=args.control_noise, encoder_lr_scale=args.encoder_lr_scale,
                       val_sessions=tuple(int(v) for v in args.val_sessions.split(",")))
    n_train = len(split(demos, tcfg)[0])
    counts = sorted({min(int(c), n_train) for c in args.counts.split(",")}) if args.counts else [n_train]
    report["points"] = []
    for n in counts:
        cfg = dataclasses.replace(tcfg, max_episodes=None if n == n_train else n)
        if args.steps:  # the same number of gradient steps at every count (a fair data-efficiency curve)
            cfg = dataclasses.replace(cfg, steps=args.steps)
        t0 = time.perf_counter()
        summary = train(demos, out / f"n{n}", cfg, pcfg, progress=args.progress, evaluate_layouts=(),
                        wrist_data=args.wrist_data, backbone=args.backbone)
        train_s = time.perf_counter() - t0
        policy = VisualPolicy.load(out / f"n{n}" / "policy")
        point = {"train_episodes": summary["train_episodes"], "train_frames": summary["train_frames"],
                 "epochs": summary["epochs"], "steps": summary["steps"],
                 "best_val_l1": summary["best_val_l1"], "train_s": train_s}
        report["points"].append(point)  # filled in below, the file written after every split's evaluation
        layouts = ("validation", "evaluation") if (args.final_eval and n == n_train) else ("validation",)
        if args.eval_splits:
            layouts = tuple(x for x in args.eval_splits.split(",") if x)
        for split_name in layouts:
            t0 = time.perf_counter()
            ev = evaluate_policy(policy, split_name)
            point[f"{split_name}_eval"] = {k: ev[k] for k in ("success_rate", "successes", "episodes", "wilson95",
                                                              "causes", "outcomes") if k in ev}
            point[f"{split_name}_eval_s"] = time.perf_counter() - t0
            # a run cut by a time limit keeps the evaluations it finished
            (out / "pipeline.json").write_text(json.dumps(report, indent=2))
        print(json.dumps(point), file=sys.stderr, flush=True)
        (out / "pipeline.json").write_text(json.dumps(report, indent=2))
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--sessions", type=int, default=CollectConfig.sessions)
    ap.add_argument("--per-session", type=int, default=CollectConfig.per_session)
    ap.add_argument("--image-size", type=int, default=CollectConfig.image_size, help="px, square")
    ap.add_argument("--data-seed", type=int, default=CollectConfig.seed, help="the demonstrations' seed")
    ap.add_argument("--encoder", default=VisualPolicyConfig.encoder, help="an irr_jax.encoders preset")
    ap.add_argument("--token-dim", type=int, default=VisualPolicyConfig.token_dim)
    ap.add_argument("--keypoints", type=int, default=VisualPolicyConfig.keypoints, help="spatial-softmax keypoints")
    ap.add_argument("--stem-keypoints", type=int, default=VisualPolicyConfig.stem_keypoints,
                    help="keypoints over the encoder's convolutional stem map")
    ap.add_argument("--epochs", type=int, default=TrainConfig.epochs)
    ap.add_argument("--time-budget", type=float, default=TrainConfig.time_budget_s, help="s per point (0: none)")
    ap.add_argument("--batch", type=int, default=TrainConfig.batch_size)
    ap.add_argument("--lr", type=float, default=TrainConfig.learning_rate)
    ap.add_argument("--seed", type=int, default=TrainConfig.seed, help="the training seed")
    ap.add_argument("--val-sessions", default="4", help="comma-separated held-out sessions")
    ap.add_argument("--steps", type=int, default=0,
                    help="gradient steps per point, epochs set from it, no time budget (0: --epochs/--time-budget)")
    ap.add_argument("--counts", default="", help="comma-separated training-episode counts (default: all)")
    ap.add_argument("--final-eval", action="store_true", help="the full set also on the 50 evaluation layouts")
    ap.add_argument("--write-dataset", help="also write the demos as a LeRobot dataset here")
    ap.add_argument("--data", help="train on this recorded dataset instead of collecting (LeRobot v3.0 layout)")
    ap.add_argument("--wrist-data", help="with --data: the same episodes seen by the wrist camera (two views)")
    ap.add_argument("--both-cameras", action="store_true", help="collect both cameras in memory: a two-view pi_0")
    ap.add_argument("--perturb-rate", type=float, default=0.0, help="DART pushes at collection (irr-jax demos)")
    ap.add_argument("--backbone", help="start the encoder from this pretrained backbone directory")
    ap.add_argument("--encoder-lr-scale", type=float, default=TrainConfig.encoder_lr_scale)
    ap.add_argument("--gripper-weight", type=float, default=TrainConfig.gripper_weight)
    ap.add_argument("--control-noise", type=float, default=TrainConfig.control_noise_m, help="m")
    ap.add_argument("--relative-perception", action="store_true")
    ap.add_argument("--relative-control", action="store_true")
    ap.add_argument("--eval-splits", default="", help="comma-separated layout sets (overrides --final-eval's)")
    ap.add_argument("--no-progress", dest="progress", action="store_false")
    return run_json(lambda: pipeline(ap.parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
