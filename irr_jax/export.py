"""Export a residual from a training checkpoint for the robot (CLI around `irr_jax.agents.export`).

    irr-jax export runs/residual/ckpt exported/ [--best | --step N] [--encoder-spec spec.json]
                                                          [--no-onnx]

Reads the checkpoint's `policy`, `config` and `meta` items (no env or base policy is built), writes the
directory described in `irr_jax.agents.export` and prints its manifest summary as JSON. The encoder spec is
the checkpoint's (`meta["encoder"]`) unless --encoder-spec gives one. Policies trained on privileged poses are
refused with exit status 2, like any other export error.
"""

from __future__ import annotations

import pathlib

from irr_jax.agents.checkpoint import CheckpointError, Checkpoints
from irr_jax.agents.export import export_policy


def export_checkpoint(checkpoint_dir, out_dir, step: int | None = None, best: bool = False,
                      encoder_spec: dict | None = None, onnx: bool = True) -> pathlib.Path:
    """Export the policy of checkpoint `step` (newest by default; best-so-far with best=True)."""
    policy, config, meta = Checkpoints(checkpoint_dir).restore_policy(step=step, best=best)
    if not config:
        raise CheckpointError(f"{checkpoint_dir}: the checkpoint has no config saved beside it")
    spec = encoder_spec if encoder_spec is not None else meta.get("encoder") or None
    norm = policy["normalizer"]
    return export_policy(policy["actor"], norm["mean"], norm["var"], config, meta.get("env_config") or None,
                         out_dir, encoder_spec=spec, onnx=onnx)
