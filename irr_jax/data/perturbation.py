"""DART-style perturbations of a demonstration: the arm is pushed off the operator's path, the operator corrects.

    config = PerturbationConfig(rate=0.04)                 # off by default (rate 0)
    state = PerturbationState.initial()
    state, push = perturbation_step(state, key, config)    # push [3] m per step, added to the executed command only

Imitation from demonstrations that stay on the operator's own path compounds its errors: once the learned policy
drifts a few centimetres, it sees states no demonstration visited (Ross et al. 2011). DART (Laskey et al. 2017)
widens the demonstrated states at collection time: the command the arm *executes* is the operator's plus a
perturbation, the command *recorded* as the label is the operator's alone, so the demos show how to come back.
Here the perturbation is a push: now and then (`rate` per step) a constant TCP velocity in a random direction for
a few steps (`steps`, `speed_m_per_step`); the operator's law, closed on the state, corrects it on its own. On a
real robot the same data come from an operator nudged by the system (or from an assistant pushing the arm); the
dataset's `action` column is the label, `observation.executed_action` the command S executed, push included.
Pure and vmappable; the same key gives the same pushes.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct


@dataclasses.dataclass(frozen=True)
class PerturbationConfig:
    rate: float = 0.0  # chance per step to start a push (0: no perturbation, the demos as recorded before)
    steps: tuple[int, int] = (2, 6)  # length of a push, control steps (uniform)
    speed_m_per_step: tuple[float, float] = (0.004, 0.010)  # the push's TCP speed, m per 0.2 s step (uniform)
    vertical: tuple[float, float] = (-0.2, 0.5)  # the push direction's z component relative to its horizontal
    #                                              unit vector (uniform): mostly sideways, more up than down

    def validate(self) -> PerturbationConfig:
        if not 0.0 <= self.rate <= 1.0:
            raise ValueError(f"rate must be a probability per step in [0, 1], got {self.rate}")
        if self.steps[0] < 1 or self.steps[1] < self.steps[0]:
            raise ValueError(f"steps must be 1 <= low <= high (control steps), got {self.steps}")
        lo, hi = self.speed_m_per_step
        if not 0.0 < lo <= hi:
            raise ValueError(f"speed_m_per_step must be 0 < low <= high (m per step), got {self.speed_m_per_step}")
        if self.vertical[1] < self.vertical[0]:
            raise ValueError(f"vertical must be low <= high, got {self.vertical}")
        return self

    @property
    def enabled(self) -> bool:
        return self.rate > 0.0


@struct.dataclass
class PerturbationState:
    steps_left: jax.Array  # [] int32 control steps of the current push still to come
    velocity: jax.Array  # [3] m per step, the current push

    @staticmethod
    def initial() -> PerturbationState:
        return PerturbationState(jnp.int32(0), jnp.zeros(3, jnp.float32))


def perturbation_step(state: PerturbationState, rng: jax.Array, config: PerturbationConfig
                      ) -> tuple[PerturbationState, jax.Array]:
    """The push [3] (m per step, world frame) to add to this step's executed TCP translation, and the next state."""
    c = config
    k_start, k_len, k_dir, k_up, k_speed = jax.random.split(rng, 5)
    start = (state.steps_left == 0) & jax.random.bernoulli(k_start, c.rate)
    angle = jax.random.uniform(k_dir, (), minval=0.0, maxval=2 * jnp.pi)
    up = jax.random.uniform(k_up, (), minval=c.vertical[0], maxval=c.vertical[1])
    direction = jnp.stack([jnp.cos(angle), jnp.sin(angle), up])
    speed = jax.random.uniform(k_speed, (), minval=c.speed_m_per_step[0], maxval=c.speed_m_per_step[1])
    new_velocity = speed * direction / jnp.linalg.norm(direction)
    length = jax.random.randint(k_len, (), c.steps[0], c.steps[1] + 1)
    steps_left = jnp.where(start, length, state.steps_left)
    velocity = jnp.where(start, new_velocity, state.velocity)
    push = jnp.where(steps_left > 0, velocity, 0.0)
    return PerturbationState(jnp.maximum(steps_left - 1, 0).astype(jnp.int32), velocity.astype(jnp.float32)), push
