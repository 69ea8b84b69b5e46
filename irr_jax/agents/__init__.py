"""Residual SAC pieces: eq. 7 (the bounded residual), the device replay buffer, networks and losses; the learner
loop is `irr_jax.agents.sac` (`ResidualSAC`, `train`)."""

from irr_jax.agents.losses import actor_loss, alpha_loss, critic_loss
from irr_jax.agents.networks import Actor, DoubleCritic, deterministic, tanh_gaussian_sample
from irr_jax.agents.replay import ReplayState, replay_init, replay_insert, replay_sample
from irr_jax.agents.residual import ResidualConfig, residual_action

__all__ = ["Actor", "DoubleCritic", "ReplayState", "ResidualConfig", "actor_loss", "alpha_loss", "critic_loss",
           "deterministic", "replay_init", "replay_insert", "replay_sample", "residual_action",
           "tanh_gaussian_sample"]
