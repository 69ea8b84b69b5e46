"""`irr-jax calibrate` as a script (the same flags): python scripts/irr_agreement.py --help."""

import sys

from irr_jax.experiments.agreement import main

if __name__ == "__main__":
    sys.exit(main())
