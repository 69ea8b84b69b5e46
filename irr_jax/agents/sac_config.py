"""The residual learner's settings: `SACConfig` (a frozen dataclass, saved beside every checkpoint as JSON), the
rules a config must keep before a `ResidualSAC` is built from it, and its reading back from a checkpoint's JSON."""

from __future__ import annotations

import dataclasses

from irr_jax.agents.residual import ResidualConfig


@dataclasses.dataclass(frozen=True)
class SACConfig:
    num_envs: int = 64
    epochs: int = 10
    iterations_per_epoch: int = 50  # env steps (all envs) per compiled call
    updates_per_iteration: int = 1  # update-to-data ratio (gradient steps per batched env step)
    batch_size: int = 256  # a multiple of num_envs, or a divisor of it
    buffer_capacity: int = 100_000  # transitions (rounded down to a multiple of num_envs)
    n_step: int = 1  # n of the n-step return targets
    bf16_features: bool = False  # store obs / next_obs in bfloat16 in the replay buffer
    actor_warmup_updates: int = 1000  # critic-only updates first: an untrained critic must not steer the residual
    gamma: float = 0.99
    tau: float = 0.005
    learning_rate: float = 3e-4
    hidden: tuple[int, ...] = (256, 256)
    layer_norm: bool = True
    init_alpha: float = 0.1
    residual_l2: float = 0.0  # lambda of the actor's |delta|^2 penalty (0 = plain SAC)
    init_log_std: float = -1.0  # pre-tanh exploration std exp(.) at the start (precise tasks want less)
    execute: int = 2  # base-policy chunk actions executed per query
    residual: ResidualConfig = ResidualConfig()
    sim_only_features: bool = True  # privileged poses stand in for z_t: such a policy must not be exported
    time_feature: bool = False  # append obs["time"] (attempt clock / deadline): the critic can see the deadline
    reset_chunk: int = 0  # envs reset per loop iteration when episodes end (0: N/32; N: one reset of all N, the
    #                       cost of resetting every env whenever any finishes)
    devices: int = 1  # data-parallel devices (0 = all of jax.devices()); num_envs and batch_size divide by it
    seed: int = 0


def config_from_dict(d: dict) -> SACConfig:
    """The `SACConfig` a checkpoint saved as JSON; fields this version lacks are an error (another wrote it)."""
    fields = {f.name for f in dataclasses.fields(SACConfig)}
    unknown = sorted(set(d) - fields)
    if unknown:
        raise ValueError(f"config has fields {unknown} that this SACConfig lacks (it has {sorted(fields)})")
    d = dict(d)
    if isinstance(d.get("residual"), dict):
        d["residual"] = ResidualConfig(**d["residual"])
    if "hidden" in d:
        d["hidden"] = tuple(d["hidden"])
    return SACConfig(**d)


def check_config(c: SACConfig) -> SACConfig:
    """`c`, once its sizes and rates agree with each other (ValueError naming the field otherwise)."""
    if c.batch_size > c.buffer_capacity:
        raise ValueError(f"batch_size {c.batch_size} exceeds buffer_capacity {c.buffer_capacity}")
    if c.buffer_capacity < c.num_envs * max(2, c.n_step):
        raise ValueError(f"buffer_capacity {c.buffer_capacity} must hold at least max(2, n_step) = "
                         f"{max(2, c.n_step)} steps of {c.num_envs} envs")
    if c.batch_size % c.num_envs and c.num_envs % c.batch_size:
        raise ValueError(f"batch_size {c.batch_size} must be a multiple or a divisor of num_envs {c.num_envs}")
    if not 0 <= c.reset_chunk <= c.num_envs:
        raise ValueError(f"reset_chunk must be in 0..num_envs ({c.num_envs}; 0 = N/32), got {c.reset_chunk}")
    if c.n_step < 1:
        raise ValueError(f"n_step must be >= 1, got {c.n_step}")
    if not 0 < c.tau <= 1:
        raise ValueError(f"tau must be in (0, 1] (the target's Polyak rate per update), got {c.tau}")
    if not c.init_alpha > 0:
        raise ValueError(f"init_alpha must be > 0 (the temperature is learned in log space), got {c.init_alpha}")
    return c
