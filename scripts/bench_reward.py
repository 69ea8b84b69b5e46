"""kNN reward and ablation-grid throughput, printed as JSON.

A wrapper of `irr_jax.perf.reward_speed` (`irr-jax bench reward`, same flags)."""

import sys

from irr_jax.perf.reward_speed import main

if __name__ == "__main__":
    sys.exit(main())
