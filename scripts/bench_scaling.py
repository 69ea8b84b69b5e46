"""Data-parallel scaling of the env and the residual learner over a host's devices (JSON).

A wrapper of `irr_jax.perf.scaling` (`irr-jax bench scaling`, same flags)."""

import sys

from irr_jax.perf.scaling import main

if __name__ == "__main__":
    sys.exit(main())
