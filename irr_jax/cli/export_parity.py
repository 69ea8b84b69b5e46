"""`irr-jax export-parity`: the command line of `irr_jax.experiments.export_parity`, the library that does the work: a
trained residual's export against the training code, on the run's own closed-loop observations, as JSON."""

from __future__ import annotations

import argparse
import sys

from irr_jax.agents.checkpoint import CheckpointError
from irr_jax.cli_support import BAD_INPUT, emit_summary
from irr_jax.experiments import export_parity as library  # its docstring is the command's --help
from irr_jax.experiments.export_parity import parity


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=library.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint", help="the ckpt/ directory of a training run on z_t (exportable features)")
    ap.add_argument("--best", action="store_true", help="the best-so-far checkpoint (default: newest)")
    ap.add_argument("--layouts", type=int, default=4, help="validation layouts driven (the first N)")
    ap.add_argument("--steps", type=int, default=40, help="control steps per layout")
    ap.add_argument("--phi", help="as `irr-jax eval --phi`")
    ap.add_argument("--export-dir", help="where the export goes (default: a temporary directory)")
    ap.add_argument("--seed", type=int, default=0, help="the base's noise on the driven layouts")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "export-parity")
    if refused_output(args.out, args.overwrite, "file", "a parity report"):
        return 2
    try:
        out = parity(args)
        emit_summary(out)
        return 0 if out["within_bound"] and not out["refused_count"] else 1
    except (*BAD_INPUT, CheckpointError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
