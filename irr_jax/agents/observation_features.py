"""The residual's input vector and its running normalization.

x_t = [privileged (sim-only) | z_t (when the observation has it) | proprio p_t | task g | clock | a0], and the
running mean and variance the learner normalizes it by (part of the training state, exported with the actor).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Normalizer:
    mean: jax.Array
    var: jax.Array
    count: jax.Array

    def __call__(self, x):
        return (x - self.mean) / jnp.sqrt(self.var + 1e-6)

    def update(self, batch):
        n = batch.shape[0]
        tot = self.count + n
        delta = batch.mean(0) - self.mean
        mean = self.mean + delta * n / tot
        var = (self.var * self.count + batch.var(0) * n + delta**2 * self.count * n / tot) / tot
        return Normalizer(mean, var, tot)


def features(obs: dict, a0: jax.Array, sim_only: bool, time: bool = False) -> jax.Array:
    """[privileged (sim-only) | z (when obs has it) | proprio | task | time (with `time`) | a0] on the last axis."""
    parts = [obs["privileged"]] if sim_only else ([obs["z"]] if "z" in obs else [])
    parts += [obs["proprio"], obs["task"]]
    if time:
        if "time" not in obs:
            raise ValueError(f"time_feature=True but the env's policy_obs has no 'time' (keys {sorted(obs)})")
        parts.append(obs["time"])
    return jnp.concatenate(parts + [a0], axis=-1)
