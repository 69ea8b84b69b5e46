"""`irr-jax train` as a script (the same flags): python scripts/train_residual.py --help."""

import sys

from irr_jax.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
