"""Encoder throughput in bf16: Flax vs timm (PyTorch, SDPA, torch.compile where it works), JSON.

A wrapper of `irr_jax.perf.encoder_speed` (`irr-jax bench encoder`, same flags)."""

import sys

from irr_jax.perf.encoder_speed import main

if __name__ == "__main__":
    sys.exit(main())
