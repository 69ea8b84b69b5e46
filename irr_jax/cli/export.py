"""Export a residual from a training checkpoint for the robot (`irr_jax.agents.export.export_checkpoint`).

    irr-jax export runs/residual/ckpt exported/ [--best | --step N] [--encoder-spec spec.json]
                                                          [--no-onnx] [--overwrite]

Reads the checkpoint's `policy`, `config` and `meta` items (no env or base policy is built), writes the
directory described in `irr_jax.agents.export` and prints its manifest summary as JSON. The encoder spec is
the checkpoint's (`meta["encoder"]`) unless --encoder-spec gives one. Policies trained on privileged poses are
refused with exit status 2, like any other export error. The weights are checked finite and the written folder is
verified by the robot's loader before it is renamed into place; an existing, non-empty `exported/` is refused
unless --overwrite.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from irr_jax.agents.checkpoint import CheckpointError
from irr_jax.agents.export import export_checkpoint


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import emit_summary

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint", help="the Checkpoints directory of a training run")
    ap.add_argument("out", help="directory to write the export into")
    pick = ap.add_mutually_exclusive_group()
    pick.add_argument("--step", type=int, help="checkpoint step (default: newest)")
    pick.add_argument("--best", action="store_true", help="the best-so-far checkpoint")
    ap.add_argument("--encoder-spec", help="JSON file with the EmbeddingSpec that produced z_t")
    ap.add_argument("--no-onnx", action="store_true", help="skip actor.onnx (no jax2onnx needed)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing, non-empty OUT folder")
    args = parse_args(ap, argv, "export")
    spec = json.loads(pathlib.Path(args.encoder_spec).read_text()) if args.encoder_spec else None
    try:
        out = export_checkpoint(args.checkpoint, args.out, args.step, args.best, spec, onnx=not args.no_onnx,
                                overwrite=args.overwrite)
    except (CheckpointError, ValueError, ImportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    manifest = json.loads((out / "manifest.json").read_text())
    emit_summary({"out": str(out), "feature_dim": manifest["feature_dim"], "encoder": manifest["encoder"],
                  "files": manifest["files"]})
    return 0


if __name__ == "__main__":
    sys.exit(main())
