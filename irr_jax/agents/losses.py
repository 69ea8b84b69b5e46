"""SAC losses as pure functions of the networks' apply functions (so tests can plug in known functions).

    critic:  y = r + gamma_n (1 - terminal) [min_i Q'_i(s', a') - alpha log pi(a' | s')],  a' ~ pi(. | s')
             (gamma_n = batch["discount"] per row when present: gamma^m for an m-step return)
             L_Q = sum_i mean (Q_i(s, a) - y)^2 / 2          (time-limit truncations bootstrap: terminal = 0)
    actor:   L_pi = mean [alpha log pi(a | s) - min_i Q_i(s, a) + lambda |a|^2],  a ~ pi(. | s)
             (lambda >= 0 keeps the residual near zero where the critic knows nothing; 0 is plain SAC)
    alpha:   L_alpha = -mean [log_alpha (log pi(a | s) + target_entropy)]
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

QFn = Callable[[dict, jax.Array, jax.Array], jax.Array]  # (params, obs, action) -> Q [2, B]
SampleFn = Callable[[dict, jax.Array, jax.Array], tuple[jax.Array, jax.Array]]  # (params, obs, rng) -> a, logp


def critic_loss(critic_params, target_params, actor_params, alpha, batch: dict, rng, q_fn: QFn,
                sample_fn: SampleFn, gamma_n: float) -> tuple[jax.Array, dict]:
    """batch: obs, action (the sampled delta), reward, next_obs, terminal (1 = true terminal), all [B, ...];
    optional discount [B] overrides gamma_n."""
    next_a, next_logp = sample_fn(actor_params, batch["next_obs"], rng)
    q_next = jnp.min(q_fn(target_params, batch["next_obs"], next_a), axis=0) - alpha * next_logp
    discount = batch.get("discount", gamma_n)
    target = jax.lax.stop_gradient(batch["reward"] + discount * (1.0 - batch["terminal"]) * q_next)
    q = q_fn(critic_params, batch["obs"], batch["action"])
    loss = 0.5 * jnp.sum(jnp.mean((q - target[None]) ** 2, axis=1))
    return loss, {"q": jnp.mean(q), "target": jnp.mean(target)}


def actor_loss(actor_params, critic_params, alpha, obs, rng, q_fn: QFn, sample_fn: SampleFn,
               action_l2: float = 0.0) -> tuple[jax.Array, jax.Array]:
    a, logp = sample_fn(actor_params, obs, rng)
    q = jnp.min(q_fn(critic_params, obs, a), axis=0)
    return jnp.mean(alpha * logp - q + action_l2 * jnp.sum(a**2, axis=-1)), logp


def alpha_loss(log_alpha: jax.Array, logp: jax.Array, target_entropy: float) -> jax.Array:
    return -jnp.mean(log_alpha * jax.lax.stop_gradient(logp + target_entropy))
