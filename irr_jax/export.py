"""Export a residual from a training checkpoint for the robot (CLI around `irr_jax.agents.export`).

    irr-jax export runs/residual/ckpt exported/ [--best | --step N] [--encoder-spec spec.json]
                                                          [--no-onnx] [--overwrite]

Reads the checkpoint's `policy`, `config` and `meta` items (no env or base policy is built), writes the
directory described in `irr_jax.agents.export` and prints its manifest summary as JSON. The encoder spec is
the checkpoint's (`meta["encoder"]`) unless --encoder-spec gives one. Policies trained on privileged poses are
refused with exit status 2, like any other export error. The weights are checked finite and the written folder is
verified by the robot's loader before it is renamed into place; an existing, non-empty `exported/` is refused
unless --overwrite.
"""

from __future__ import annotations

import pathlib

from irr_jax.agents.checkpoint import CheckpointError, Checkpoints
from irr_jax.agents.export import export_policy, refuse_existing


def export_checkpoint(checkpoint_dir, out_dir, step: int | None = None, best: bool = False,
                      encoder_spec: dict | None = None, onnx: bool = True, overwrite: bool = False) -> pathlib.Path:
    """Export the policy of checkpoint `step` (newest by default; best-so-far with best=True)."""
    refuse_existing(out_dir, overwrite)  # before the checkpoint is read
    policy, config, meta = Checkpoints(checkpoint_dir).restore_policy(step=step, best=best)
    if not config:
        raise CheckpointError(f"{checkpoint_dir}: the checkpoint has no config saved beside it")
    spec = encoder_spec if encoder_spec is not None else meta.get("encoder") or None
    norm = policy["normalizer"]
    return export_policy(policy["actor"], norm["mean"], norm["var"], config, meta.get("env_config") or None,
                         out_dir, encoder_spec=spec, onnx=onnx, overwrite=overwrite)
