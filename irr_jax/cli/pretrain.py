"""`irr-jax pretrain`: the command line of `irr_jax.pretraining.masked_modeling`, the library that does the work:
pretrain a visual backbone self-supervised (masked image modelling) on rendered scenes of the cell.

    irr-jax pretrain --out runs/backbone                         # the default: vit_cell96_p12_medium, 3,000 steps
    irr-jax pretrain --out runs/bb_cpu --encoder tiny_dinov2 --steps 20 --batch-scenes 8 --image-size 32   # seconds

OUT/backbone (backbone.safetensors + backbone.json with its hashes) is rewritten every --log-every steps, so a
stopped run keeps its last saved weights; `irr-jax train-base --backbone OUT/backbone` starts pi_0 from it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from irr_jax.cli_support import run_json
from irr_jax.pretraining.masked_modeling import PretrainConfig
from irr_jax.pretraining.scenes import SceneSamplerConfig

DESCRIPTION = "Pretrain a visual backbone self-supervised (masked image modelling) on rendered scenes of the cell."


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    d, s = PretrainConfig(), SceneSamplerConfig()
    ap = argparse.ArgumentParser(description=DESCRIPTION, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--out", required=True, help="run directory (backbone/, progress.jsonl, summary.json)")
    ap.add_argument("--encoder", default=d.encoder, help="a single-branch irr_jax.encoders preset")
    ap.add_argument("--steps", type=int, default=d.steps, help="optimizer steps")
    ap.add_argument("--batch-scenes", type=int, default=d.batch_scenes, help="scenes per step (an image per camera)")
    ap.add_argument("--lr", type=float, default=d.learning_rate, help="peak learning rate")
    ap.add_argument("--warmup-steps", type=int, default=d.warmup_steps, help="linear warm-up steps")
    ap.add_argument("--mask-ratio", type=float, default=d.mask_ratio, help="fraction of patches hidden")
    ap.add_argument("--time-budget", type=float, default=d.time_budget_s, help="s (0: no limit)")
    ap.add_argument("--log-every", type=int, default=d.log_every, help="steps between progress rows and saves")
    ap.add_argument("--image-size", type=int, default=s.image_size, help="px: the rendered images (pi_0's)")
    ap.add_argument("--cameras", default=",".join(s.cameras), help="comma-separated: third_person, wrist")
    ap.add_argument("--no-shadows", action="store_true", help="render without shadow rays (faster, for tests)")
    ap.add_argument("--seed", type=int, default=d.seed, help="the scenes' and the initialization's seed")
    ap.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "pretrain")
    if refused_output(args.out, args.overwrite, "dir", "a pretraining run"):
        return 2

    def run() -> dict:
        from irr_jax.pretraining.masked_modeling import pretrain

        cams = tuple(c.strip() for c in args.cameras.split(",") if c.strip())
        sampler = dataclasses.replace(s, image_size=args.image_size, cameras=cams, shadows=not args.no_shadows)
        cfg = PretrainConfig(encoder=args.encoder, steps=args.steps, batch_scenes=args.batch_scenes,
                             learning_rate=args.lr, warmup_steps=args.warmup_steps, mask_ratio=args.mask_ratio,
                             time_budget_s=args.time_budget, log_every=args.log_every, seed=args.seed,
                             sampler=sampler).validate()
        return pretrain(cfg, args.out, progress=args.progress)

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
