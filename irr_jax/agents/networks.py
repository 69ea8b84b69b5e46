"""SAC networks in Flax linen: a tanh-Gaussian actor and twin Q critics (optional LayerNorm)."""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    layer_norm: bool = False
    out_kernel_init: nn.initializers.Initializer = nn.initializers.lecun_normal()
    out_bias_init: nn.initializers.Initializer = nn.initializers.zeros

    @nn.compact
    def __call__(self, x):
        for i, h in enumerate(self.hidden):
            x = nn.Dense(h, name=f"dense_{i}")(x)
            if self.layer_norm:
                x = nn.LayerNorm(name=f"norm_{i}")(x)
            x = nn.relu(x)
        return nn.Dense(self.out, kernel_init=self.out_kernel_init, bias_init=self.out_bias_init, name="out")(x)


class Actor(nn.Module):
    """obs [..., O] -> (mean [..., A], log_std [..., A]) of the pre-tanh Gaussian.

    The output layer starts at zero weight: the initial residual is exactly 0 (the combined controller starts
    as the base policy), with exploration std exp(init_log_std).
    """

    action_dim: int
    hidden: Sequence[int] = (256, 256)
    layer_norm: bool = False
    init_log_std: float = -1.0

    @nn.compact
    def __call__(self, obs):
        a = self.action_dim
        bias = lambda key, shape, dtype=jnp.float32: jnp.concatenate(
            [jnp.zeros(a, dtype), jnp.full(a, self.init_log_std, dtype)])
        y = MLP(self.hidden, 2 * a, self.layer_norm, nn.initializers.zeros, bias, name="mlp")(obs)
        mean, log_std = jnp.split(y, 2, axis=-1)
        return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


class DoubleCritic(nn.Module):
    """(obs [..., O], action [..., A]) -> Q [2, ...] from two independent MLPs."""

    hidden: Sequence[int] = (256, 256)
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs, action):
        x = jnp.concatenate([obs, action], axis=-1)
        qs = [MLP(self.hidden, 1, self.layer_norm, name=f"q{i}")(x)[..., 0] for i in range(2)]
        return jnp.stack(qs)


def tanh_gaussian_sample(mean: jax.Array, log_std: jax.Array, rng: jax.Array) -> tuple[jax.Array, jax.Array]:
    """delta = tanh(mean + std * eps) in (-1, 1)^A and its log-density (with the tanh change of variables)."""
    std = jnp.exp(log_std)
    eps = jax.random.normal(rng, mean.shape)
    u = mean + std * eps
    logp_u = jnp.sum(-0.5 * eps**2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)
    # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), numerically stable
    correction = jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)
    return jnp.tanh(u), logp_u - correction


def deterministic(mean: jax.Array) -> jax.Array:
    """The deterministic residual used for evaluation and export: tanh(mean)."""
    return jnp.tanh(mean)
