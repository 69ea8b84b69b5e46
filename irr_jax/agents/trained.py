"""A checkpointed residual put back on what it trained over: its base (weights hash checked), the cell with the
checkpoint's timing and, for a z_t residual, phi with the spec it trained on (`irr-jax eval`, `calibrate
--residual` and `export-parity` load it the same way)."""

from __future__ import annotations

import dataclasses

from irr_jax.agents.checkpoint import CheckpointError, Checkpoints
from irr_jax.agents.sac import Normalizer, ResidualSAC, config_from_dict
from irr_jax.envs import make
from irr_jax.policies.base_choice import base_from_record

TIMING = ("ctrl_dt", "sim_dt", "episode_time", "window_steps", "retreat_steps")


def z_t_embedding(cfg, meta: dict, phi_dir=None):
    """image -> z_t for a residual trained on z_t (None for privileged features): phi from `phi_dir` or the
    checkpoint's meta["phi"], with the pooling of the spec it trained on (meta["encoder"]); a phi whose spec differs
    (other weights, size or preprocessing) is refused."""
    if cfg.sim_only_features:
        return None
    spec = meta.get("encoder")
    phi_dir = phi_dir or meta.get("phi")
    if not spec or not phi_dir:
        raise ValueError("the residual reads z_t, but the checkpoint names no phi or no encoder spec: pass --phi")
    from irr_jax.policies.visual import VisualPolicy

    phi = VisualPolicy.load(phi_dir)
    pooling = spec["pooling"]
    got = dataclasses.asdict(phi.embedding_spec(pooling))
    if got != spec:
        raise ValueError(f"phi {phi_dir} embeds with {got}, but the residual trained on z_t from {spec}")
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
    try:
        base = base_from_record(meta.get("base_policy"))
    except (ValueError, FileNotFoundError) as e:
        raise TrainedResidualError(f"{checkpoint}: its base policy: {e}") from e
    env = make("cube_to_container", backend=backend, **base.env_overrides)
    saved = meta.get("env_config") or {}
    bad = {k: (saved[k], getattr(env.config, k)) for k in TIMING if k in saved and saved[k] != getattr(env.config, k)}
    if bad:
        raise TrainedResidualError(f"the checkpoint's env differs from the default cell (saved, default): {bad}")
    try:
        embed = z_t_embedding(cfg, meta, phi_dir)
    except (ValueError, FileNotFoundError) as e:
        raise TrainedResidualError(f"{checkpoint}: {e}") from e
    sac = ResidualSAC(env, base.policy, dataclasses.replace(cfg, devices=1), embed=embed)
    params = {"actor": policy["actor"], "normalizer": Normalizer(**policy["normalizer"])}
    return TrainedResidual(base, env, sac, params, cfg, meta)
