"""`irr-jax probe`: the command line of `irr_jax.benchmarks.backbone_probes`, the library that does the work: linear
probes of what frozen encoders encode (cube position, cube in the container, gripper width) on fresh rendered scenes.

    irr-jax probe --backbone runs/backbone/backbone --out probes.json     # backbone vs random init vs the shipped phi

Three encoders by default: the backbone, a random initialization of its architecture (the control: what the
architecture and the probe alone reach), and phi, the encoder of the shipped pi_0 (`--phi`, a policy directory);
and the raw pixels, 24 x 24 (the control without an encoder: what a linear readout of the image itself reaches).
"""

from __future__ import annotations

import argparse
import json
import sys

from irr_jax.cli_support import run_json

DESCRIPTION = ("Linear probes of what frozen encoders encode (cube position, cube in the container, gripper width) "
               "on fresh rendered scenes.")


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=DESCRIPTION, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--backbone", required=True, help="a backbone directory (irr-jax pretrain's OUT/backbone)")
    ap.add_argument("--phi", default="shipped", help="a visual policy directory whose encoder is compared "
                    "('shipped': the default pi_0's; 'none': leave it out)")
    ap.add_argument("--train-scenes", type=int, default=3000, help="fresh scenes the probes are fitted on")
    ap.add_argument("--test-scenes", type=int, default=1500, help="other fresh scenes they are scored on")
    ap.add_argument("--image-size", type=int, default=96, help="px: the rendered images")
    ap.add_argument("--no-shadows", action="store_true", help="render without shadow rays (faster)")
    ap.add_argument("--seed", type=int, default=1, help="the scenes' seed (the test scenes use seed + 1)")
    ap.add_argument("--out", help="also write the report here (JSON)")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "probe")
    if refused_output(args.out, args.overwrite, "file", "a probe report"):
        return 2

    def run() -> dict:
        import dataclasses

        import jax

        from irr_jax.benchmarks.backbone_probes import pixel_features, probe_encoders, probe_scenes
        from irr_jax.pretraining.masked_modeling import load_backbone
        from irr_jax.pretraining.scenes import SceneSampler, SceneSamplerConfig

        if min(args.train_scenes, args.test_scenes) < 20:
            raise ValueError(f"--train-scenes ({args.train_scenes}) and --test-scenes ({args.test_scenes}) must be "
                             ">= 20")
        enc, params, meta = load_backbone(args.backbone)
        encoders = {"backbone": (enc, params), "random_init": (enc, enc.init(jax.random.PRNGKey(args.seed))),
                    "raw_pixels": pixel_features}
        if args.phi != "none":
            from irr_jax.policies.visual import VisualPolicy, default_checkpoint

            policy = VisualPolicy.load(default_checkpoint() if args.phi == "shipped" else args.phi)
            encoders["phi"] = (policy.encoder, policy.params["encoder"])
        sampler = SceneSampler(dataclasses.replace(SceneSamplerConfig(), image_size=args.image_size,
                                                   shadows=not args.no_shadows))
        train = probe_scenes(sampler, args.train_scenes, args.seed)
        test = probe_scenes(sampler, args.test_scenes, args.seed + 1)
        report = {"probes": probe_encoders(encoders, train, test), "backbone": str(args.backbone),
                  "backbone_encoder": meta["encoder"], "backbone_params_hash": meta["encoder_params_hash"],
                  "phi": args.phi, "train_scenes": args.train_scenes, "test_scenes": args.test_scenes,
                  "seed": args.seed}
        if args.out:
            with open(args.out, "w") as f:
                f.write(json.dumps(report, indent=2) + "\n")
        return report

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
