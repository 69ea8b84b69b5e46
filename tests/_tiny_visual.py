"""The tiny visual pi_0 the tests build: the shipped architecture at test size (56 px, random weights)."""

from __future__ import annotations

import jax
import numpy as np

from irr_jax.policies.visual import Normalization, VisualPolicy, VisualPolicyConfig

TINY = VisualPolicyConfig(encoder="tiny_dinov2", token_dim=4, keypoints=4, proprio_embed=8, hidden=(32,))


def tiny_normalization(action_std: float = 1.0) -> Normalization:
    """Identity state normalization; actions scaled by `action_std` (small: commands that move a little)."""
    return Normalization(np.zeros(20, np.float32), np.ones(20, np.float32), np.zeros(7, np.float32),
                         np.full(7, action_std, np.float32))


def tiny_visual_policy(seed: int = 0, action_std: float = 1.0, config: VisualPolicyConfig = TINY) -> VisualPolicy:
    return VisualPolicy(config, VisualPolicy.init_params(config, jax.random.PRNGKey(seed)),
                        tiny_normalization(action_std))
