"""`irr-jax ship-policy`: the command line of `irr_jax.policies.shipping.ship_policy`: a trained visual policy
copied under `assets/` (the embedded default unless --dest) with a README of how it was made and what it scored."""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

DESCRIPTION = ("Ship a trained visual policy: copy RUN/policy (verified) to DEST with a README of its training "
               "command, data, selection, weights' SHA-256, phi's spec and results.")


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import run_json
    from irr_jax.policies.visual import default_checkpoint

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--run", required=True, help="a training run directory (irr-jax train-base --out RUN)")
    ap.add_argument("--evaluation", help="JSON of the one evaluation-layout run (irr-jax eval-base --out FILE)")
    ap.add_argument("--dest", default=str(default_checkpoint()), help="where the checkpoint goes")
    ap.add_argument("--note", default="", help="a paragraph for the README: what this checkpoint is for")
    ap.add_argument("--overwrite", action="store_true", help="replace a checkpoint already at DEST")
    args = parse_args(ap, argv, "ship-policy")

    def run() -> dict:
        from irr_jax.cli.run_folder import guard_files
        from irr_jax.policies.shipping import ship_policy

        dest = pathlib.Path(args.dest)
        guard_files([dest / "policy.safetensors", dest / "policy.json", dest / "README.md"], args.overwrite,
                    "a shipped checkpoint")
        evaluation = json.loads(pathlib.Path(args.evaluation).read_text()) if args.evaluation else None
        return ship_policy(args.run, dest, evaluation, args.note)

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
