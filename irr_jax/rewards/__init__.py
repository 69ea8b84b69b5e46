"""The IRR reward: eq. 1-6 of the seed paper, reference banks, calibration, metrics and ablations; the learner's
pluggable terminal rewards r_T (oracle, geometric, IRR) are `irr_jax.rewards.terminal`."""

from irr_jax.rewards.ablation import AblationGrid, run_ablation
from irr_jax.rewards.bank import EmbeddingSpec, ReferenceBank, check_disjoint, split_episodes
from irr_jax.rewards.calibration import (
                                         RewardHead,
                                         Threshold,
                                         loo_distances,
                                         select_tau,
                                         threshold_calibrated,
                                         threshold_positive_only,
                                         threshold_unsupervised,
)
from irr_jax.rewards.knn import (
    knn_distance,
    knn_indices,
    normalize,
    persistence,
    score,
    success_decision,
    terminal_reward,
)

__all__ = ["AblationGrid", "EmbeddingSpec", "ReferenceBank", "RewardHead", "Threshold", "check_disjoint",
           "knn_distance", "knn_indices", "loo_distances", "normalize", "persistence", "run_ablation", "score",
           "select_tau", "split_episodes", "success_decision", "terminal_reward", "threshold_calibrated",
           "threshold_positive_only", "threshold_unsupervised"]
