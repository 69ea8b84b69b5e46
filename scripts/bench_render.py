"""Renderer throughput: frames/s at 64^2 / 96^2 / 128^2 / 224^2, the ratio to the counted floor and to MuJoCo's own

A wrapper of `irr_jax.perf.render_speed` (`irr-jax bench render`, same flags)."""

import sys

from irr_jax.perf.render_speed import main

if __name__ == "__main__":
    sys.exit(main())
