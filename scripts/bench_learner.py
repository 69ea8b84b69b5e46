"""Learner speed of the residual SAC: gradient updates/s at given batch sizes and env steps/s of the

A wrapper of `irr_jax.perf.learner_speed` (`irr-jax bench learner`, same flags)."""

import sys

from irr_jax.perf.learner_speed import main

if __name__ == "__main__":
    sys.exit(main())
