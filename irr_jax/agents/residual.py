"""Eq. 7 of the seed paper: the bounded residual on the base policy's Cartesian command.

    a_exec = S(a0 + B * delta),   delta ~ pi_theta(. | z, p, g, a0),   delta in [-1, 1]^6

`residual_action` forms a0 + B * delta on the six Cartesian components (TCP translation in m and rotation
vector in rad per control step, base frame); the gripper command stays a0's. S is the env's execution
constraint layer (`irr_jax.envs.constraints.execution_constraints`), applied inside `env.step`, which records
the executed action in `state.pipeline_state.a_exec` and whether S clipped in `.clipped`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class ResidualConfig:
    """B of eq. 7: the largest correction per axis and control step."""

    translation: float = 0.01  # m per step on each of x, y, z (the imperfect base moves at most 6 mm per step)
    rotation: float = 0.1  # rad per step on each rotation-vector component (the base's drift reaches 0.08)
    #                        (0: a translation-only residual, e.g. over a visual base that cannot absorb wrist jitter)

    def __post_init__(self):
        for name in ("translation", "rotation"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v < float("inf")):
                raise ValueError(f"ResidualConfig.{name} (B) must be a finite value >= 0, got {v!r}")

    @property
    def scale(self) -> jax.Array:
        return jnp.array([self.translation] * 3 + [self.rotation] * 3, jnp.float32)


def residual_action(a0: jax.Array, delta: jax.Array, config: ResidualConfig) -> jax.Array:
    """Eq. 7 before S: a0 [..., 7] + B * delta [..., 6] on the Cartesian part; gripper from a0. -> [..., 7].

    delta is the policy's choice in [-1, 1] (it is clipped here so B really bounds the correction).
    """
    if a0.shape[-1] != 7 or delta.shape[-1] != 6 or a0.shape[:-1] != delta.shape[:-1]:
        raise ValueError(f"a0 must be [..., 7] and delta [..., 6] with the same batch, got {a0.shape}, {delta.shape}")
    cart = a0[..., :6] + config.scale * jnp.clip(delta, -1.0, 1.0)
    return jnp.concatenate([cart, a0[..., 6:]], axis=-1)
