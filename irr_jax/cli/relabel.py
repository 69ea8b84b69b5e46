"""`irr-jax relabel`: the command line of `irr_jax.imitation.relabel`, the library that does the work: dAgger: roll a
learned base policy out, and have the operator's law label every state it visits."""

from __future__ import annotations

import argparse
import pathlib
import sys

from irr_jax.cli_support import run_json
from irr_jax.imitation.relabel import RelabelConfig, relabelled_rollouts, save_relabelled

DESCRIPTION = (  # the library's own summary: what --help says first
    "DAgger: roll a learned base policy out, and have the operator's law label every state it visits.")


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.policies.visual import VisualPolicy

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--policy", required=True, help="a visual policy directory (a run's OUT/policy)")
    ap.add_argument("--out", required=True, help="the .npz to write")
    ap.add_argument("--episodes", type=int, default=RelabelConfig.episodes, help="attempts rolled out and relabelled")
    ap.add_argument("--batch", type=int, default=RelabelConfig.batch, help="envs per compiled rollout")
    ap.add_argument("--expert-fraction", type=float, default=RelabelConfig.expert_fraction,
                    help="beta: chance a query executes the expert's chunk instead of the policy's")
    ap.add_argument("--release-tolerance", type=float, default=RelabelConfig.release_tolerance_m,
                    help="m: the labeller opens the gripper within this of the container's centre")
    ap.add_argument("--episode-time", type=float, default=RelabelConfig.episode_time_s, help="s, the deadline")
    ap.add_argument("--seed", type=int, default=0, help="layouts, scenes and the mixing (use a new one per round)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    args = parse_args(ap, argv, "relabel")

    def run() -> dict:
        out = pathlib.Path(args.out)
        if out.exists() and not args.overwrite:
            raise FileExistsError(f"{out} exists (pass --overwrite to replace it)")
        cfg = RelabelConfig(episodes=args.episodes, batch=min(args.batch, args.episodes),
                            expert_fraction=args.expert_fraction, episode_time_s=args.episode_time,
                            release_tolerance_m=args.release_tolerance,
                            seed=args.seed).validate()
        rows, summary = relabelled_rollouts(VisualPolicy.load(args.policy), cfg)
        save_relabelled(out, rows, {**summary, "policy": args.policy})
        return {**summary, "out": str(out), "bytes_on_disk": out.stat().st_size}

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
