"""A checkpointed residual put back on what it trained over: its base (weights hash checked), the cell with the
checkpoint's timing and, for a z_t residual, phi with the spec it trained on (`irr-jax eval`, `calibrate
--residual` and `export-parity` load it the same way)."""

from __future__ import annotations

import dataclasses
import os
import pathlib

from irr_jax.agents.checkpoint import CheckpointError, Checkpoints
from irr_jax.agents.sac import Normalizer, ResidualSAC
from irr_jax.agents.sac_config import config_from_dict
from irr_jax.envs import make
from irr_jax.policies.base_choice import base_from_record, merge_env_overrides

TIMING = ("ctrl_dt", "sim_dt", "episode_time", "window_steps", "retreat_steps")


def path_record(path, checkpoint_dir) -> dict:
    """How a checkpoint names an input directory (phi, a visual base): the path as given and the same path relative
    to the checkpoint directory, so a run moved or evaluated from another working folder still finds it."""
    rel = os.path.relpath(pathlib.Path(path).absolute(), pathlib.Path(checkpoint_dir).absolute())
    return {"path": str(path), "from_checkpoint": rel}


def resolve_recorded(path, from_checkpoint, checkpoint_dir) -> pathlib.Path | None:
    """The recorded input directory: `path` where it exists from here, else `from_checkpoint` (relative to the
    checkpoint directory) where that exists, else `path` as recorded (its loader then says what is missing)."""
    if path is None and from_checkpoint is None:
        return None
    if path is not None and pathlib.Path(path).exists():
        return pathlib.Path(path)
    if from_checkpoint is not None and checkpoint_dir is not None:
        there = pathlib.Path(checkpoint_dir) / from_checkpoint
        if there.exists():
            return there
    return pathlib.Path(path if path is not None else from_checkpoint)


def z_t_phi(cfg, meta: dict, phi_dir=None, checkpoint_dir=None):
    """(phi, pooling) for a residual trained on z_t (None for privileged features): phi from `phi_dir` or the
    checkpoint's record of it (meta["phi"], found from here or from the checkpoint directory), with the pooling of
    the spec it trained on (meta["encoder"]); a phi whose spec or weights hash differs is refused."""
    if cfg.sim_only_features:
        return None
    spec = meta.get("encoder")
    ref = meta.get("phi_ref") or {}
    phi_dir = phi_dir or resolve_recorded(meta.get("phi"), ref.get("from_checkpoint"), checkpoint_dir)
    if not spec or not phi_dir:
        raise ValueError("the residual reads z_t, but the checkpoint names no phi or no encoder spec: pass --phi")
    from irr_jax.policies.visual import VisualPolicy

    phi = VisualPolicy.load(phi_dir)
    want = ref.get("weights_sha256")
    if want and phi.meta.get("weights_sha256") != want:
        raise ValueError(f"phi {phi_dir} has weights {phi.meta.get('weights_sha256')}, but the residual trained on "
                         f"z_t from weights {want}")
    pooling = spec["pooling"]
    got = dataclasses.asdict(phi.embedding_spec(pooling))
    if got != spec:
        raise ValueError(f"phi {phi_dir} embeds with {got}, but the residual trained on z_t from {spec}")
    return phi, pooling


def z_t_embedding(cfg, meta: dict, phi_dir=None, checkpoint_dir=None):
    """image -> z_t for a residual trained on z_t (None for privileged features): `z_t_phi`'s phi and pooling."""
    found = z_t_phi(cfg, meta, phi_dir, checkpoint_dir)
    if found is None:
        return None
    phi, pooling = found
    return lambda img: phi.embed(img[None], pooling)[0]


def non_finite_leaf(tree) -> str:
    """The path ('actor/params/mlp/out/kernel') of the first floating leaf of `tree` with a NaN or inf, or ''."""
    import jax
    import numpy as np

    for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
        a = np.asarray(leaf)
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            return "/".join(str(getattr(k, "key", k)) for k in path)
    return ""


class TrainedResidualError(ValueError):
    """A checkpoint that cannot be put back on its base: the message names the checkpoint and the stage."""


@dataclasses.dataclass(frozen=True)
class TrainedResidual:
    """A checkpointed residual rebuilt with what it trained over: `sac.residual_apply(params, ...)` is its
    deterministic combined controller on `env` over `base`."""

    base: object  # BaseChoice
    env: object
    sac: ResidualSAC
    params: dict
    config: object  # SACConfig
    meta: dict


def load_trained_residual(checkpoint, step: int | None = None, best: bool = False, backend: str = "mujoco",
                          phi_dir=None) -> TrainedResidual:
    """The policy of checkpoint `step` (newest by default; best-so-far with best=True) with its base (weights hash
    checked), the default cell with the checkpoint's timing (a mismatch is refused) and, for a z_t residual, phi
    (`z_t_embedding`). Raises TrainedResidualError."""
    try:
        policy, config, meta = Checkpoints(checkpoint).restore_policy(step=step, best=best)
        cfg = config_from_dict(config)
    except (CheckpointError, ValueError, TypeError, FileNotFoundError) as e:
        raise TrainedResidualError(f"cannot load {checkpoint}: {e}") from e
    bad = non_finite_leaf(policy)
    if bad:  # corrupted or diverged: every episode would end INVALID, and it must never be exported
        raise TrainedResidualError(f"cannot load {checkpoint}: policy {bad} has non-finite values (NaN or inf; a "
                                   f"corrupted or diverged checkpoint); expected all finite")
    where = pathlib.Path(checkpoint)
    try:
        base = base_from_record(meta.get("base_policy"), where)
    except (ValueError, FileNotFoundError) as e:
        raise TrainedResidualError(f"{checkpoint}: its base policy: {e}") from e
    try:
        found = z_t_phi(cfg, meta, phi_dir, where)
        env_kw = dict(base.env_overrides)
        embed = None
        if found is not None:  # z_t is phi's embedding of each step's image: the env renders it, as in training
            phi, pooling = found
            embed = lambda img: phi.embed(img[None], pooling)[0]  # noqa: E731
            env_kw = merge_env_overrides(base.env_overrides, {"render": True, "render_size": phi.config.image_size},
                                         "the residual's z_t")
    except (ValueError, FileNotFoundError) as e:
        raise TrainedResidualError(f"{checkpoint}: {e}") from e
    env = make("cube_to_container", backend=backend, **env_kw)
    saved = meta.get("env_config") or {}
    bad = {k: (saved[k], getattr(env.config, k)) for k in TIMING if k in saved and saved[k] != getattr(env.config, k)}
    if bad:
        raise TrainedResidualError(f"the checkpoint's env differs from the default cell (saved, default): {bad}")
    sac = ResidualSAC(env, base.policy, dataclasses.replace(cfg, devices=1), embed=embed)
    params = {"actor": policy["actor"], "normalizer": Normalizer(**policy["normalizer"])}
    return TrainedResidual(base, env, sac, params, cfg, meta)
