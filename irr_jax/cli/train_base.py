"""`irr-jax train-base`: the command line of `irr_jax.imitation.train`, the library that does the work: train the visual
base policy pi_0 by imitation (L1 on 5-action chunks) from a demonstration dataset."""

from __future__ import annotations

import argparse
import sys

from irr_jax.cli_support import int_list, run_json, split_names
from irr_jax.imitation.train import train
from irr_jax.imitation.train_config import TrainConfig
from irr_jax.policies.visual import VisualPolicyConfig

DESCRIPTION = (  # the library's own summary: what --help says first
    'Train the visual base policy pi_0 by imitation (L1 on 5-action chunks) from a demonstration dataset.')


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--data", required=True, help="demonstration dataset (LeRobot v3.0 layout)")
    ap.add_argument("--out", required=True, help="run directory (the policy goes to OUT/policy)")
    ap.add_argument("--epochs", type=int, default=TrainConfig.epochs, help="passes over the training episodes")
    ap.add_argument("--time-budget", type=float, default=TrainConfig.time_budget_s, help="s (0: no limit)")
    ap.add_argument("--batch", type=int, default=TrainConfig.batch_size, help="samples per gradient step")
    ap.add_argument("--lr", type=float, default=TrainConfig.learning_rate, help="Adam's learning rate")
    ap.add_argument("--val-sessions", default="4", help="comma-separated held-out sessions")
    ap.add_argument("--max-episodes", type=int, help="train on the first N training episodes only")
    ap.add_argument("--steps", type=int, default=0, help="gradient steps whatever the data size (epochs from it, "
                    "no time budget): the same budget at every point of a data-efficiency curve")
    ap.add_argument("--seed", type=int, default=0, help="initialisation, batches and augmentation")
    ap.add_argument("--final-eval", action="store_true", help="also evaluate once on the 50 evaluation layouts")
    ap.add_argument("--encoder", default=VisualPolicyConfig.encoder, help="an irr_jax.encoders preset")
    ap.add_argument("--token-dim", type=int, default=VisualPolicyConfig.token_dim, help="width of the encoder's tokens")
    ap.add_argument("--keypoints", type=int, default=VisualPolicyConfig.keypoints, help="spatial-softmax keypoints")
    ap.add_argument("--stem-keypoints", type=int, default=VisualPolicyConfig.stem_keypoints,
                    help="keypoints over the encoder's convolutional stem map")
    ap.add_argument("--shift-px", type=int, default=TrainConfig.shift_px, help="random-shift augmentation, px")
    ap.add_argument("--offset-weight", type=float, default=TrainConfig.offset_weight,
                    help="weight of the goal-offset loss")
    ap.add_argument("--no-goal-offsets", action="store_true", help="no goal-offset head (actions alone)")
    ap.add_argument("--gripper-weight", type=float, default=TrainConfig.gripper_weight,
                    help="weight of the gripper channel's L1 in the training loss")
    ap.add_argument("--control-noise", type=float, default=TrainConfig.control_noise_m,
                    help="m: control learns from the hindsight offsets + this Gaussian noise (0: from predictions)")
    ap.add_argument("--relative-control", action="store_true", help="control reads the predicted offsets, the TCP "
                    "height and the gripper width only (VisualPolicyConfig.relative_control)")
    ap.add_argument("--relative-perception", action="store_true", help="the goal-offset MLP reads the TCP orientation "
                    "and gripper width of p_t only (VisualPolicyConfig.relative_perception)")
    ap.add_argument("--world-goals", action="store_true", help="perception predicts the grasp and release points in "
                    "the robot's frame; the offsets follow from the TCP pose (VisualPolicyConfig.world_goals)")
    ap.add_argument("--no-velocity", action="store_true", help="hide p_t's joint velocities from the policy "
                    "(the copycat shortcut: continuing the current motion)")
    ap.add_argument("--wrist", action="store_true", help="also the wrist camera's view (a second image input)")
    ap.add_argument("--wrist-data", help="the same episodes recorded by the wrist camera (when --data has no "
                    "wrist video): e.g. irr-jax demos --camera wrist with the same seed")
    ap.add_argument("--relabelled", nargs="+", default=[], help="DAgger rows (.npz of python -m "
                    "irr_jax.imitation.relabel) to train on beside the demos")
    ap.add_argument("--init", help="start from this policy directory (same architecture flags; its normalization "
                    "is kept): a DAgger round fine-tuning the last")
    ap.add_argument("--backbone", help="start the encoder from this pretrained backbone directory (irr-jax pretrain; "
                    "--encoder must be its preset)")
    ap.add_argument("--encoder-lr-scale", type=float, default=TrainConfig.encoder_lr_scale,
                    help="the encoder's learning rate as a fraction of the head's (0: frozen)")
    ap.add_argument("--eval-splits", default=None, help="comma-separated layout sets evaluated at the end (default: "
                    "validation, and evaluation with --final-eval)")
    ap.add_argument("--resume", action="store_true", help="continue the run in OUT from its last checkpoint")
    ap.add_argument("--overwrite", action="store_true", help="replace the run already in OUT")
    args = parse_args(ap, argv, "train-base")

    def run() -> dict:
        from irr_jax.cli.run_folder import clear_run_outputs, guard_run_folder

        guard_run_folder(args.out, args.overwrite, args.resume, marker="progress.jsonl")  # before anything loads
        if args.overwrite:
            clear_run_outputs(args.out, ("ckpt", "progress.jsonl", "policy", "summary.json", "command.json"))
        val_sessions = int_list(args.val_sessions, "--val-sessions", nonempty=True)
        cfg = TrainConfig(epochs=args.epochs, time_budget_s=args.time_budget, batch_size=args.batch,
                          learning_rate=args.lr, val_sessions=val_sessions,
                          max_episodes=args.max_episodes, steps=args.steps, seed=args.seed, shift_px=args.shift_px,
                          offset_weight=args.offset_weight, control_noise_m=args.control_noise,
                          gripper_weight=args.gripper_weight, encoder_lr_scale=args.encoder_lr_scale)
        layouts = ("validation", "evaluation") if args.final_eval else ("validation",)
        if args.eval_splits is not None:
            layouts = split_names(args.eval_splits, "--eval-splits")
        pcfg = VisualPolicyConfig(encoder=args.encoder, token_dim=args.token_dim, keypoints=args.keypoints,
                                  stem_keypoints=args.stem_keypoints, goal_offsets=not args.no_goal_offsets,
                                  wrist=args.wrist or args.wrist_data is not None,
                                  velocity_input=not args.no_velocity, relative_control=args.relative_control,
                                  relative_perception=args.relative_perception, world_goals=args.world_goals)
        return train(args.data, args.out, cfg, pcfg, resume=args.resume, evaluate_layouts=layouts,
                     wrist_data=args.wrist_data, relabelled=tuple(args.relabelled),
                     init=args.init, backbone=args.backbone)

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
