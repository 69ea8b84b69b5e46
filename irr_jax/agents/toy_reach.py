"""A seconds-to-compile stand-in for the cell with the env interface `ResidualSAC` uses, for checks of the learner's
plumbing (sharding, multi-process, resume) where the physics would only cost compile time.

The task: move a point p in R^6 to a goal g drawn uniformly in [-1, 1]^6 within `horizon` steps; reward -|p - g|^2
each step; actions are clipped to +-0.5 per axis. `biased_reach_base` is a base policy that overshoots every axis by
a fixed 0.3, the error a residual must learn to cancel.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import State
from flax import struct


@struct.dataclass
class ToyCell:
    """The toy's pipeline state, with the fields `ResidualSAC` reads from the cell's (a_exec, clipped, cause)."""

    p: jax.Array
    g: jax.Array
    a_exec: jax.Array
    clipped: jax.Array
    cause: jax.Array
    step: jax.Array


class ToyReach:
    """The 6-D reach task (module docstring); brax-style reset(rng) / step(state, action) / policy_obs(state)."""

    class config:  # noqa: N801 - mirrors the EnvConfig fields the learner and its benchmark read
        ctrl_dt = 0.2
        n_substeps = 1  # one "physics" update per control step

    horizon = 8

    def state(self, p, g, t, reward, a):
        return State(pipeline_state=ToyCell(p, g, a, jnp.bool_(False), jnp.int32(0), t), obs=p, reward=reward,
                     done=(t >= self.horizon).astype(jnp.float32), metrics={}, info={})

    def reset(self, rng):
        g = jax.random.uniform(rng, (6,), minval=-1, maxval=1)
        return self.state(jnp.zeros(6), g, jnp.int32(0), jnp.float32(0), jnp.zeros(7))

    def step(self, s, a):
        cs = s.pipeline_state
        p = cs.p + jnp.clip(a[:6], -0.5, 0.5)
        return self.state(p, cs.g, cs.step + 1, -jnp.sum((p - cs.g) ** 2), a)

    def policy_obs(self, s):
        return {"proprio": s.pipeline_state.p, "task": jnp.zeros(1), "privileged": s.pipeline_state.g}


def biased_reach_base(obs, rng):
    """A 5-action chunk that moves half way to the goal plus 0.3 on every axis (gripper 0); rng unused."""
    del rng
    step = 0.5 * (obs["privileged"] - obs["proprio"]) + 0.3
    return jnp.tile(jnp.concatenate([step, jnp.zeros(1)])[None], (5, 1))
