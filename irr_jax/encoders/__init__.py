"""Flax port of OpenVLA's frozen visual encoder (DINOv2-reg4 + SigLIP So400m, "dinosiglip-vit-so-224px").

    enc = irr_jax.encoders.create("dinosiglip_224")
    params = enc.load(path_or_mapping, naming="openvla" | "timm" | "hf")   # or enc.init(rng)
    feats = enc.features(params, enc.preprocess(images_uint8))            # [B, 256, 2176]
"""

from irr_jax.encoders.embedding import EmbeddingSpec, normalize
from irr_jax.encoders.encoder import POOLINGS, PRESETS, Encoder, create, params_hash, pool, pool_features
from irr_jax.encoders.loading import CheckpointError, load_params
from irr_jax.encoders.vit import ViT, ViTConfig

__all__ = ["CheckpointError", "EmbeddingSpec", "Encoder", "POOLINGS", "PRESETS", "ViT", "ViTConfig", "create",
           "load_params", "normalize", "params_hash", "pool", "pool_features"]
