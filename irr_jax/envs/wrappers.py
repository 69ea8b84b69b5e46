"""Wrappers: vmap over N envs, episode limits and auto-reset with a fresh layout.

brax's own `VmapWrapper`, `EpisodeWrapper` and `AutoResetWrapper` run on `Racer3PickPlace` unchanged (all
per-episode variables live in `state.pipeline_state`, which brax's auto-reset restores). brax's auto-reset
restarts every env from the *same* first state; `AutoResetWrapper` below draws a new training layout instead,
which is what off-policy training on the placement protocol needs.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper

__all__ = ["AutoResetWrapper", "EpisodeWrapper", "VmapWrapper", "wrap_for_training", "where_done"]


def where_done(done: jax.Array, a, b):
    """Per-env select over pytrees: a where done, else b (done [N] broadcast over trailing axes)."""

    def pick(x, y):
        d = jnp.reshape(done, done.shape + (1,) * (x.ndim - done.ndim)) > 0
        return jnp.where(d, x, y)

    return jax.tree.map(pick, a, b)


class AutoResetWrapper(Wrapper):
    """Resets each done env to a freshly sampled layout (key carried in `state.info["reset_rng"]`).

    Wraps a *batched* env (after `VmapWrapper`): reset is computed for every env each step and selected where
    done, so the compiled step has no data-dependent control flow.
    """

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        keys = jax.vmap(lambda k: jax.random.fold_in(k, 1))(_per_env_keys(rng, state.done.shape[0]))
        state.info["reset_rng"] = keys
        return state

    def step(self, state: State, action: jax.Array) -> State:
        keys = state.info["reset_rng"]
        next_keys, reset_keys = jax.vmap(lambda k: tuple(jax.random.split(k)))(keys)
        state = self.env.step(state, action)
        fresh = self.env.reset(reset_keys)  # batched reset from one key per env
        fresh.info.update({k: v for k, v in state.info.items() if k not in fresh.info})
        fresh.info["reset_rng"] = next_keys
        merged = where_done(state.done, fresh.replace(done=state.done, reward=state.reward, metrics=state.metrics),
                            state.replace(info={**state.info, "reset_rng": next_keys}))
        return merged


def _per_env_keys(rng: jax.Array, n: int) -> jax.Array:
    return jax.random.split(rng, n) if rng.ndim == 1 else rng


class _KeyedVmap(Wrapper):
    """VmapWrapper whose reset takes either one key (split into batch_size) or a batch of keys."""

    def __init__(self, env: Env, batch_size: int):
        super().__init__(env)
        self.batch_size = batch_size

    def reset(self, rng: jax.Array) -> State:
        return jax.vmap(self.env.reset)(_per_env_keys(rng, self.batch_size))

    def step(self, state: State, action: jax.Array) -> State:
        return jax.vmap(self.env.step)(state, action)


def wrap_for_training(env: Env, num_envs: int, episode_length: int | None = None) -> Env:
    """N envs, optional extra step limit (brax EpisodeWrapper: sets info['truncation']), fresh-layout reset."""
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if episode_length is not None:
        env = EpisodeWrapper(env, episode_length, action_repeat=1)
    return AutoResetWrapper(_KeyedVmap(env, num_envs))
