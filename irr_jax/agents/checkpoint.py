"""Training checkpoints with orbax: the whole `TrainState` plus the policy, the config and run metadata.

    mgr = Checkpoints("runs/x/ckpt", max_to_keep=3)
    mgr.save(step, ts, config, meta={"env_config": env.config}, metrics={"success": 0.82})
    ts = mgr.restore(like=ts)            # newest complete periodic checkpoint, bit-exact
    ts = mgr.restore(like=ts, best=True) # the best-so-far one (highest metrics[best_metric])
    pol = mgr.restore_policy()           # actor + normalizer only, no template needed (export)

Each step directory holds the items `state` (networks, targets, optimizer states, temperature, normalizer,
replay buffer unless save_replay=False, env state, rng, counters), `policy` (actor variables, normalizer
mean/var/count), `config` (the `SACConfig` as JSON) and `meta` (JSON: env config, encoder spec, metrics, and the
policy arrays' SHA-256, checked by `restore_policy`: garbled weights never reach an export or an evaluation). Orbax
writes into a temporary directory and renames it when complete, so a process killed mid-save leaves only an
unfinished `*.orbax-checkpoint-tmp-*` directory that is ignored. Best-so-far checkpoints live in `best/`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

import jax
import orbax.checkpoint as ocp


class CheckpointError(RuntimeError):
    pass


def _json(obj) -> dict:
    if obj is None:
        return {}
    if dataclasses.is_dataclass(obj):
        obj = dataclasses.asdict(obj)
    return json.loads(json.dumps(obj, default=lambda v: dataclasses.asdict(v) if dataclasses.is_dataclass(v)
                                 else str(v)))


def _fill_empty(tree):
    """Orbax cannot store zero-size arrays (MJX Data has some): save a scalar placeholder for each."""
    return jax.tree.map(lambda v: jax.numpy.zeros((), v.dtype) if getattr(v, "size", 1) == 0 else v, tree)


def _restore_empty(restored, like):
    return jax.tree.map(lambda r, v: v if getattr(v, "size", 1) == 0 else r, restored, like)


def policy_digest(policy) -> str:
    """SHA-256 over the policy's arrays (each leaf's path, dtype, shape and bytes): saved in meta, checked when the
    policy is restored, so bytes garbled on disk are refused instead of decoding to (finite) nonsense weights."""
    import hashlib

    import numpy as np

    h = hashlib.sha256()
    for path, leaf in jax.tree_util.tree_flatten_with_path(policy)[0]:
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(f"{jax.tree_util.keystr(path)}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _policy(ts) -> dict:
    n = ts.normalizer
    return {"actor": ts.actor, "normalizer": {"mean": n.mean, "var": n.var, "count": n.count}}


class Checkpoints:
    """Periodic (newest `max_to_keep`) and best-so-far checkpoints of one training run."""

    def __init__(self, directory, max_to_keep: int = 3, best_metric: str = "success", save_replay: bool = True):
        self.dir = pathlib.Path(directory).absolute()
        self.best_metric, self.save_replay = best_metric, save_replay
        opts = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
        self.mgr = ocp.CheckpointManager(self.dir, options=opts)
        best = ocp.CheckpointManagerOptions(max_to_keep=1, create=True, best_fn=lambda m: m[best_metric],
                                            best_mode="max")
        self.best = ocp.CheckpointManager(self.dir / "best", options=best)

    def _manager(self, best: bool):
        return self.best if best else self.mgr

    def best_value(self) -> float | None:
        step = self.best.latest_step()
        if step is None:
            return None
        return float(self._read_meta(self.best, step)["metrics"][self.best_metric])

    def save(self, step: int, ts, config=None, meta: dict | None = None, metrics: dict | None = None) -> bool:
        """Save `ts` as periodic checkpoint `step`; also as best-so-far when metrics[best_metric] beats it.

        Returns whether it became the best. Blocks until the files are complete."""
        state = ts if self.save_replay else ts.replace(replay=None)
        metrics = {k: float(v) for k, v in (metrics or {}).items()}
        policy = jax.device_get(_policy(ts))
        items = {"state": ocp.args.StandardSave(_fill_empty(state)), "policy": ocp.args.StandardSave(policy),
                 "config": ocp.args.JsonSave(_json(config)),
                 "meta": ocp.args.JsonSave({**_json(meta), "metrics": metrics, "replay_saved": self.save_replay,
                                            "policy_sha256": policy_digest(policy)})}
        self.mgr.save(step, args=ocp.args.Composite(**items))
        self.mgr.wait_until_finished()
        value = metrics.get(self.best_metric)
        if value is None or math.isnan(value):
            return False
        prev = self.best_value()
        if prev is not None and value <= prev:
            return False
        self.best.save(step, args=ocp.args.Composite(**items), metrics=metrics, force=True)
        self.best.wait_until_finished()
        return True

    def latest_step(self, best: bool = False) -> int | None:
        return self._manager(best).latest_step()

    def _step(self, best: bool, step: int | None) -> tuple[ocp.CheckpointManager, int]:
        mgr = self._manager(best)
        step = mgr.latest_step() if step is None else step
        if step is None:
            raise CheckpointError(f"no complete {'best ' if best else ''}checkpoint in {mgr.directory}")
        if step not in mgr.all_steps():
            raise CheckpointError(f"no checkpoint {step} in {mgr.directory}; have {sorted(mgr.all_steps())}")
        return mgr, step

    def _restore(self, mgr, step, **items):
        try:
            return mgr.restore(step, args=ocp.args.Composite(**items))
        except Exception as e:  # orbax raises several types for missing / truncated / corrupted files
            raise CheckpointError(f"checkpoint {step} in {mgr.directory} cannot be restored: "
                                  f"{type(e).__name__}: {(str(e).strip().splitlines() or [''])[0][:300]}") from e

    def restore_intact(self, like) -> tuple[object, int, list[str]]:
        """(state, step, why each newer one was skipped): the newest periodic checkpoint that restores, so a
        truncated or corrupted newest one falls back to the one before it. CheckpointError when none restores."""
        skipped = []
        for step in sorted(self.mgr.all_steps(), reverse=True):
            try:
                return self.restore(like, step=step), step, skipped
            except CheckpointError as e:
                skipped.append(str(e))
        raise CheckpointError(skipped[-1] if skipped else f"no complete checkpoint in {self.mgr.directory}")

    def drop_after(self, step: int) -> list[int]:
        """Delete the periodic and best-so-far checkpoints after `step` (a resumed run redoes those epochs: they
        must not stay beside it); returns the periodic steps deleted."""
        gone = [s for s in self.mgr.all_steps() if s > step]
        for mgr in (self.mgr, self.best):
            for s in [s for s in mgr.all_steps() if s > step]:
                mgr.delete(s)
        return sorted(gone)

    def restore(self, like, step: int | None = None, best: bool = False):
        """The state at `step` (default: newest complete) shaped like `like` (a TrainState of the same config).

        Checkpoints saved with save_replay=False restore with like's (empty) replay buffer."""
        mgr, step = self._step(best, step)
        replay_saved = self._read_meta(mgr, step).get("replay_saved", True)
        target = like if replay_saved else like.replace(replay=None)
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _fill_empty(target))
        out = _restore_empty(self._restore(mgr, step, state=ocp.args.StandardRestore(abstract))["state"], target)
        return out if replay_saved else out.replace(replay=like.replay)

    def restore_policy(self, step: int | None = None, best: bool = False) -> tuple[dict, dict, dict]:
        """(policy {"actor", "normalizer"}, config dict, meta dict) of a checkpoint, without a template."""
        mgr, step = self._step(best, step)
        out = self._restore(mgr, step, policy=ocp.args.StandardRestore(), config=ocp.args.JsonRestore(),
                            meta=ocp.args.JsonRestore())
        want = out["meta"].get("policy_sha256")  # checkpoints saved before the hash existed are not checked
        if want is not None and policy_digest(out["policy"]) != want:
            raise CheckpointError(f"checkpoint {step} in {mgr.directory}: its policy arrays differ from the "
                                  f"SHA-256 saved with them (garbled or truncated on disk)")
        return out["policy"], out["config"], out["meta"]

    def _read_meta(self, mgr, step) -> dict:
        return self._restore(mgr, step, meta=ocp.args.JsonRestore())["meta"]
