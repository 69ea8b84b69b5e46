"""Env throughput: control and physics steps/s and compile time, MJX vs MuJoCo C, printed as JSON.

A wrapper of `irr_jax.perf.env_speed` (`irr-jax bench env`, same flags)."""

import sys

from irr_jax.perf.env_speed import main

if __name__ == "__main__":
    sys.exit(main())
