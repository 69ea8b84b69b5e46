"""Whole episodes for N envs inside one compiled loop, with an OFT-style chunked policy.

    result = rollout_episodes(env, policy, layouts, rng, execute=2)   # traced once per (env, policy, shapes)

A policy is a pure function `(obs_dict, rng) -> chunk [horizon, 7]` over `env.policy_obs(state)`; it is
queried every `execute` control steps (OFT: predict 5, execute 2). Envs that finished are frozen. Without
`record`, a `lax.while_loop` stops as soon as every env is done; with it, a `lax.scan` over the longest
possible episode returns per-step trajectories.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
from brax.envs.base import State
from flax import struct

from irr_jax.envs.pick_place import Racer3PickPlace
from irr_jax.envs.wrappers import where_done

Policy = Callable[[dict, jax.Array], jax.Array]
# (obs_dict, a0 [7], rng) -> action [7]: a per-step correction of the chunk's action (eq. 7's combined controller)
Residual = Callable[[dict, jax.Array, jax.Array], jax.Array]


@struct.dataclass
class EpisodeResult:
    """Per-episode outcomes, each [N]."""

    success: jax.Array  # bool
    cause: jax.Array  # int32 TerminationCause
    completion_time: jax.Array  # s: control steps of the attempt * ctrl_dt
    steps: jax.Array  # int32 control steps until done (attempt + retreat + window)
    clipped_fraction: jax.Array  # fraction of control steps in which S clipped
    trajectory: dict | None = None  # with record=True: per-step arrays [T, N, ...]
    window_qpos: jax.Array | None = None  # with windows=True: qpos [N, m, nq] of the m window frames (what the
    #                                       renderer needs besides the final state's mocap poses and scene)
    final_state: State | None = None  # with windows=True: each env's last state (its last window frame)


def _step_frozen(env: Racer3PickPlace, state: State, actions: jax.Array) -> State:
    new = jax.vmap(env.step)(state, actions)
    return where_done(state.done, state, new)


def _query(env: Racer3PickPlace, policy: Policy, state: State, rng: jax.Array) -> jax.Array:
    obs = jax.vmap(env.policy_obs)(state)
    return jax.vmap(policy)(obs, jax.random.split(rng, state.done.shape[0]))


@functools.partial(jax.jit, static_argnames=("env", "policy", "execute", "record", "residual", "windows"))
def rollout_episodes(env: Racer3PickPlace, policy: Policy, layouts: jax.Array, rng: jax.Array,
                     execute: int = 2, record: bool = False, residual: Residual | None = None,
                     residual_params=None, windows: bool = False) -> EpisodeResult:
    """Run len(layouts) episodes to completion. layouts [N, LAYOUT_SIZE]; rng a PRNG key.

    With `residual`, each executed chunk action a0 becomes residual(obs, a0, key) at that step (the combined
    controller of eq. 7; S is applied inside env.step). With `residual_params` (a traced pytree) it is called
    as residual(residual_params, obs, a0, key), so new weights reuse the compiled rollout. With `windows`, the
    window frames' qpos and the final states come back (`irr_jax.benchmarks.windows` renders them afterwards).
    """
    n = layouts.shape[0]
    k_reset, k_pol = jax.random.split(rng)
    state = jax.vmap(env.reset_to_layout)(layouts, jax.random.split(k_reset, n))
    n_queries = -(-env.config.max_episode_steps // execute)
    m = env.config.window_steps
    nq = state.pipeline_state.data.qpos.shape[1]
    wq0 = (jnp.zeros((n, m, nq) if windows else (n, 0)), jnp.zeros(n, jnp.int32))  # (window qpos, frames seen)

    def run_chunk(carry):
        state, key, q, clipped, wq = carry
        key, k = jax.random.split(key)
        chunk = _query(env, policy, state, k)
        if chunk.shape[1] < execute:
            raise ValueError(f"policy returned a chunk of {chunk.shape[1]} actions; execute={execute}")

        def inner(c, a):
            s, clip, wq = c
            if residual is not None:
                obs = jax.vmap(env.policy_obs)(s)
                keys = jax.random.split(jax.random.fold_in(k, s.pipeline_state.step[0]), n)
                if residual_params is None:
                    a = jax.vmap(residual)(obs, a, keys)
                else:
                    a = jax.vmap(residual, in_axes=(None, 0, 0, 0))(residual_params, obs, a, keys)
            s2 = _step_frozen(env, s, a)
            live = 1.0 - s.done
            out = {"obs": s2.obs, "a_exec": s2.pipeline_state.a_exec, "action": a, "done": s2.done,
                   "reward": s2.reward, "privileged": s2.info["privileged"],
                   "window_frame": s2.info["window_frame"] * live} if record else None
            if windows:  # window frame j of an attempt: the j-th step with window_frame set
                frame = (s2.info["window_frame"] * live) > 0
                slot = jax.nn.one_hot(jnp.minimum(wq[1], m - 1), m, dtype=bool) & frame[:, None]
                wq = (jnp.where(slot[..., None], s2.pipeline_state.data.qpos[:, None], wq[0]),
                      wq[1] + frame.astype(jnp.int32))
            return (s2, clip + live * s2.pipeline_state.clipped, wq), out

        (state, clipped, wq), traj = jax.lax.scan(inner, (state, clipped, wq), jnp.swapaxes(chunk[:, :execute], 0, 1))
        return (state, key, q + 1, clipped, wq), traj

    carry = (state, k_pol, jnp.int32(0), jnp.zeros(n), wq0)
    if record:
        carry, traj = jax.lax.scan(lambda c, _: run_chunk(c), carry, None, length=n_queries)
        traj = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), traj)
    else:
        carry = jax.lax.while_loop(lambda c: (c[2] < n_queries) & ~jnp.all(c[0].done > 0),
                                   lambda c: run_chunk(c)[0], carry)
        traj = None
    state, _, _, clipped, wq = carry
    cs = state.pipeline_state
    from irr_jax.envs.termination import TerminationCause

    return EpisodeResult(
        success=cs.cause == TerminationCause.SUCCESS, cause=cs.cause,
        completion_time=cs.attempt_steps.astype(jnp.float32) * env.config.ctrl_dt, steps=cs.step,
        clipped_fraction=clipped / jnp.maximum(cs.step, 1), trajectory=traj,
        window_qpos=wq[0] if windows else None, final_state=state if windows else None)
