"""The multi-host path on one host: N jax.distributed processes, one device each, against one process on N
devices (JSON).

A wrapper of `irr_jax.perf.multiprocess_check` (`irr-jax bench multiprocess`, same flags)."""

import sys

from irr_jax.perf.multiprocess_check import main

if __name__ == "__main__":
    sys.exit(main())
