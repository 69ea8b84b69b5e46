"""`irr-jax report`: the command line of `irr_jax.experiments.rq2_report`, the library that does the work: rQ2's report
from the residual runs' own logs: learning curves, the gain over the base, IRR's agreement."""

from __future__ import annotations

import argparse
import pathlib
import sys

from irr_jax.experiments.rq2_report import load_run, report

DESCRIPTION = (  # the library's own summary: what --help says first
    "RQ2's report from the residual runs' own logs: learning curves, the gain over the base, IRR's "
    'agreement.')


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import run_json

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--run", action="append", required=True, help="NAME=DIR or NAME=progress.jsonl (repeat)")
    ap.add_argument("--out", required=True, help="report directory")
    args = parse_args(ap, argv, "report")
    return run_json(lambda: report([load_run(s) for s in args.run], pathlib.Path(args.out)))


if __name__ == "__main__":
    sys.exit(main())
