"""`irr-jax train-vip`: the command line of `irr_jax.external.train_vip`, the library that does the work: `irr-jax
train-vip`: train the VIP encoder (the external reward of RQ2's condition 4) on a demo dataset's videos."""

from __future__ import annotations

import dataclasses
import pathlib
import sys

import jax

from irr_jax.external.train_vip import _parser, load_demo_videos
from irr_jax.external.vip import VIPConfig, train_vip


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import run_json

    args = parse_args(_parser(), argv, "train-vip")

    def go() -> dict:
        from irr_jax.cli.run_folder import guard_files

        out = pathlib.Path(args.out)
        guard_files([out / "vip.safetensors", out / "vip.json"], args.overwrite, "a VIP encoder")
        if args.stride < 1:
            raise ValueError(f"--stride must be >= 1, got {args.stride}")
        cfg = VIPConfig(image_size=args.image_size, dim=args.dim, learning_rate=args.lr, gamma=args.gamma,
                        batch_size=args.batch, steps=args.steps)
        videos, lengths, counts = load_demo_videos(args.data, args.stride, cfg.image_size)
        bar = None
        if args.progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.steps, desc="train-vip", unit="step", file=sys.stderr)
        show = (lambda n, row: (bar.update(n - bar.n), bar.set_postfix(loss=f"{row['loss']:.3f}"))) if bar else None
        enc = train_vip(videos, lengths, cfg, jax.random.PRNGKey(args.seed), progress=show)
        if bar:
            bar.close()
        enc = dataclasses.replace(enc, report={**enc.report, **counts, "data": str(args.data),
                                               "stride": args.stride, "seed": args.seed})
        out = enc.save(pathlib.Path(args.out))
        r = enc.report
        return {"out": str(out), "successful_demos": counts["successful"], "frames": r["frames"],
                "steps": r["steps"], "train_wall_s": r["train_wall_s"], "final_loss": r["curve"][-1]["loss"],
                "heldout": r["heldout"], "d_start": r["d_start"],
                "d_final_to_goal_median": r["d_final_to_goal_median"]}

    return run_json(go)


if __name__ == "__main__":
    sys.exit(main())
