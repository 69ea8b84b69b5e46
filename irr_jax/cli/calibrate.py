"""`irr-jax calibrate`: the command line of `irr_jax.experiments.agreement`, the library that does the work: how well
IRR's y-hat (eq. 6) agrees with verified success on a base policy's own attempts, as JSON."""

from __future__ import annotations

import argparse
import sys

from irr_jax.cli_support import BAD_INPUT, emit_summary
from irr_jax.envs.layouts import SPLITS
from irr_jax.experiments.agreement import agreement
from irr_jax.policies.base_choice import BASE_KINDS

DESCRIPTION = (  # the library's own summary: what --help says first
    "How well IRR's y-hat (eq. 6) agrees with verified success on a base policy's own attempts, as JSON.")


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--policy", required=True, help="visual policy directory (phi)")
    ap.add_argument("--bank", required=True, help="reference bank path (with tau and eta)")
    ap.add_argument("--base", default="imperfect", choices=BASE_KINDS, help="whose attempts are labelled")
    ap.add_argument("--base-checkpoint", help="--base visual: its policy directory (default: the shipped pi_0)")
    ap.add_argument("--residual", metavar="CKPT", help="label a trained combined controller's attempts: the ckpt/ "
                    "of an irr-jax train run (its best-so-far checkpoint; the base is the checkpoint's)")
    ap.add_argument("--split", default="validation", choices=sorted(SPLITS),
                    help="the fixed layout set whose attempts are labelled")
    ap.add_argument("--sampled", type=int, default=0, help="instead: this many sampled training layouts")
    ap.add_argument("--k", type=int, default=5, help="neighbours of eq. 3")
    ap.add_argument("--pooling", default=None, help="eq. 1's pooling (default: the bank's)")
    ap.add_argument("--calibrate", help="write the bank with eta calibrated on these attempts here")
    ap.add_argument("--target-sensitivity", type=float, default=0.9, help="--calibrate: sensitivity kept")
    ap.add_argument("--eta-rule", default="calibrated", choices=["calibrated", "unsupervised"],
                    help="--calibrate: eta from the labelled attempts (calibrated) or their scores alone")
    ap.add_argument("--seed", type=int, default=0, help="the base's noise (and the sampled layouts)")
    ap.add_argument("--gallery", help="write the disagreements (y-hat != verified success) as a PNG here")
    ap.add_argument("--gallery-max", type=int, default=16, help="--gallery: attempts shown per kind")
    ap.add_argument("--out", help="also write the JSON summary here (its run record goes beside it)")
    ap.add_argument("--overwrite", action="store_true", help="--calibrate: replace a bank already there")
    args = parse_args(ap, argv, "calibrate")
    try:
        if args.calibrate:
            import pathlib

            from irr_jax.cli.run_folder import guard_files

            cal = pathlib.Path(args.calibrate)
            guard_files([cal.with_suffix(".safetensors"), cal.with_suffix(".json"), f"{cal}.report.json"],
                        args.overwrite, "a bank")  # before the policy, the bank or the env load
        emit_summary(agreement(args))
        return 0
    except BAD_INPUT as e:  # a missing policy or bank, a refused option: one line, exit 2
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
