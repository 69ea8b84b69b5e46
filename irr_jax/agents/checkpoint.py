"""Training checkpoints with orbax: the whole `TrainState` (networks, targets, optimizer states, temperature,
normalizer, replay buffer, env state, rng, counters) plus the config as JSON, saved atomically.

    mgr = Checkpoints("runs/x/ckpt", max_to_keep=3)
    mgr.save(step, ts, config)          # periodic; orbax writes to a temporary directory and renames it
    ts = mgr.restore(like=ts)           # the newest complete checkpoint; a process killed mid-save leaves
                                        # only an unfinished temporary directory, which is ignored
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import jax
import orbax.checkpoint as ocp


class CheckpointError(RuntimeError):
    pass


class Checkpoints:
    def __init__(self, directory, max_to_keep: int = 3):
        self.dir = pathlib.Path(directory).absolute()
        self.mgr = ocp.CheckpointManager(self.dir, options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep,
                                                                                        create=True))

    def save(self, step: int, ts, config=None) -> None:
        args = {"state": ocp.args.StandardSave(ts)}
        if config is not None:
            args["config"] = ocp.args.JsonSave(json.loads(json.dumps(dataclasses.asdict(config), default=str)))
        self.mgr.save(step, args=ocp.args.Composite(**args))
        self.mgr.wait_until_finished()

    def latest_step(self) -> int | None:
        return self.mgr.latest_step()

    def restore(self, like, step: int | None = None):
        """The state at `step` (default: newest complete) shaped like `like` (a TrainState of the same config)."""
        step = self.mgr.latest_step() if step is None else step
        if step is None:
            raise CheckpointError(f"no complete checkpoint in {self.dir}")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, like)
        try:
            out = self.mgr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract)))
        except Exception as e:  # orbax raises several types for missing / truncated / corrupted files
            raise CheckpointError(f"checkpoint {step} in {self.dir} cannot be restored: {type(e).__name__}: {e}") from e
        return out["state"]
