"""`irr-jax video` as a script (the same flags): python scripts/render_rollout.py --help."""

import sys

from irr_jax.cli.video import main

if __name__ == "__main__":
    sys.exit(main())
