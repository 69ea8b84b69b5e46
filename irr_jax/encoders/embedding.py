"""The embedding z of eq. 1 and the record of how it was made.

`normalize` is eq. 1's L2 normalization; `EmbeddingSpec` names the encoder, its weights hash, the pooling P,
the preprocessing, the image size and eps, and is stored with every embedding set (reference banks check a
query's spec against their own). Pooling operators live in `irr_jax.encoders.encoder.pool`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


def normalize(features: jax.Array, eps: float = 1e-6) -> jax.Array:
    """Eq. 1: z = P(phi(o)) / (||P(phi(o))||_2 + eps) along the last axis. [..., d] -> [..., d]."""
    if eps <= 0:
        raise ValueError(f"eps must be > 0, got {eps}")
    return features / (jnp.linalg.norm(features, axis=-1, keepdims=True) + eps)


@dataclasses.dataclass(frozen=True)
class EmbeddingSpec:
    """How embeddings z were produced (eq. 1's phi, P, preprocessing and eps)."""

    encoder: str
    weights_hash: str
    pooling: str
    preprocessing: str
    image_size: int
    eps: float = 1e-6
    dim: int = 0

    def check_matches(self, other: EmbeddingSpec) -> None:
        """Raise ValueError naming every field where `other` differs."""
        diffs = [f"{f.name}: bank has {getattr(self, f.name)!r}, query has {getattr(other, f.name)!r}"
                 for f in dataclasses.fields(self) if getattr(self, f.name) != getattr(other, f.name)]
        if diffs:
            raise ValueError("embedding spec mismatch (bank vs query): " + "; ".join(diffs))
