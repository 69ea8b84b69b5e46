"""`irr-jax eval` as a script (the same arguments): python scripts/eval_residual.py --help."""

import sys

from irr_jax.cli.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
