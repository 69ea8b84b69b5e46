"""External visual rewards, not derived from the base policy: condition 4 of RQ2 (VIP's goal-embedding distance)."""

from irr_jax.external.vip import VIPConfig, VIPEncoder, train_vip, vip_loss, vip_score, vip_terminal_reward

__all__ = ["VIPConfig", "VIPEncoder", "train_vip", "vip_loss", "vip_score", "vip_terminal_reward"]
