"""Base policies pi_0: pure `(obs, rng) -> action chunk [horizon, 7]` functions (see `scripted`)."""

from irr_jax.policies.scripted import ImperfectConfig, ScriptConfig, imperfect_policy, scripted_expert

POLICIES = {"expert": scripted_expert, "imperfect": imperfect_policy}

__all__ = ["POLICIES", "ImperfectConfig", "ScriptConfig", "imperfect_policy", "scripted_expert"]
