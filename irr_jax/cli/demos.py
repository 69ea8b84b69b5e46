"""`irr-jax demos`: the command line of `irr_jax.data.collect`, the library that does the work: collect simulated
teleoperated demonstrations in sessions, as on the real robot, and write them as a dataset."""

from __future__ import annotations

import argparse
import sys

from irr_jax.cli_support import run_json
from irr_jax.data.collect import INSTRUCTIONS, CollectConfig, collect
from irr_jax.data.perturbation import PerturbationConfig
from irr_jax.envs.config import CAMERAS
from irr_jax.envs.randomize_config import SHIFTS, shift_randomization

DESCRIPTION = (  # the library's own summary: what --help says first
    'Collect simulated teleoperated demonstrations in sessions, as on the real robot, and write them as a '
    'dataset.')


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--out", required=True, help="dataset directory (LeRobot v3.0 layout)")
    ap.add_argument("--task", default="cube_to_container", choices=sorted(INSTRUCTIONS), help="the task demonstrated")
    ap.add_argument("--sessions", type=int, default=5, help="collection sittings (scene, operator noise)")
    ap.add_argument("--per-session", type=int, default=49, help="demos per sitting")
    ap.add_argument("--image-size", type=int, default=96, help="px, square")
    ap.add_argument("--camera", default="third_person", choices=(*CAMERAS, "both"), help="the camera recorded: the "
                    "policy's third-person view, or the wrist camera (a second view for a bank; the same demos, seed "
                    "for seed), or both at the very same steps (two video features of one recording: the two-view "
                    "pi_0's training data, with nothing for a second run to disagree on)")
    ap.add_argument("--seed", type=int, default=0, help="layouts, scenes and operator noise")
    ap.add_argument("--episode-time", type=float, default=CollectConfig.episode_time_s,
                    help="s, each attempt's deadline (a demo still running then is kept, labelled timeout)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    ap.add_argument("--shift", default="none", choices=list(SHIFTS), help="RQ4: draw each session's conditions from "
                    "this appearance shift (light, camera pose, colours) instead of the default session spread")
    ap.add_argument("--perturb-rate", type=float, default=0.0, help="DART: chance per step that the arm is pushed "
                    "off the operator's path for a few steps (the label stays the operator's command; 0: none)")
    args = parse_args(ap, argv, "demos")
    extra = {} if args.shift == "none" else {"session_randomization": shift_randomization(args.shift)}
    if args.perturb_rate:
        extra["perturbation"] = PerturbationConfig(rate=args.perturb_rate)
    cfg = CollectConfig(task=args.task, sessions=args.sessions, per_session=args.per_session,
                        image_size=args.image_size, seed=args.seed, episode_time_s=args.episode_time,
                        camera="third_person" if args.camera == "both" else args.camera,
                        both_cameras=args.camera == "both", **extra)
    def run() -> dict:
        if args.shift == "camera" and args.camera == "wrist":
            raise ValueError("--shift camera moves the third-person camera between sittings; the wrist camera is "
                             "bolted to the gripper: use --shift light or colour with --camera wrist")
        return collect(cfg.validate(), args.out, overwrite=args.overwrite)

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
