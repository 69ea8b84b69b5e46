"""`irr-jax report`: the command line of `irr_jax.experiments.rq2_report`, the library that does the work: rQ2's report
from the residual runs' own logs: learning curves, the gain over the base, IRR's agreement."""

from __future__ import annotations

import argparse
import pathlib
import sys

from irr_jax.experiments.effort_ledger import OperatorSeconds
from irr_jax.experiments.rq2_report import load_run, report

DESCRIPTION = (  # the library's own summary: what --help says first
    "RQ2's report from the residual runs' own logs: learning curves, the gain over the base, IRR's "
    'agreement.')


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import run_json

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--run", action="append", required=True, help="NAME=DIR or NAME=progress.jsonl (repeat)")
    ap.add_argument("--out", required=True, help="report directory")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    rates = OperatorSeconds()
    ap.add_argument("--seconds-per-demo", type=float, default=None,
                    help="s a person takes per demonstration (default: the demos' own mean duration)")
    ap.add_argument("--seconds-per-label", type=float, default=rates.per_outcome_label,
                    help="s per outcome label (the oracle's reward: one per training episode) and per calibration "
                    "label")
    ap.add_argument("--seconds-per-relabel", type=float, default=rates.per_relabelled_state,
                    help="s per relabelled state (a correction of the policy's own state)")
    ap.add_argument("--seconds-per-audit", type=float, default=rates.per_audit,
                    help="s per verified validation episode used for selection")
    ap.add_argument("--seconds-per-reset", type=float, default=rates.per_reset,
                    help="s per reset of the cell (every real episode)")
    args = parse_args(ap, argv, "report")
    if refused_output(args.out, args.overwrite, "dir", "a report"):  # only the report's own files are replaced
        return 2
    return run_json(lambda: report([load_run(s) for s in args.run], pathlib.Path(args.out), OperatorSeconds(
        per_demonstration=args.seconds_per_demo, per_relabelled_state=args.seconds_per_relabel,
        per_outcome_label=args.seconds_per_label, per_calibration_label=args.seconds_per_label,
        per_audit=args.seconds_per_audit, per_reset=args.seconds_per_reset)))


if __name__ == "__main__":
    sys.exit(main())
