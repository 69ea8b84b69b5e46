"""A ViT in Flax linen covering both OpenVLA branches: DINOv2 (CLS + registers, LayerScale) and SigLIP (MAP head).

Every module returns `(x, out)` where `out` holds intermediates (big_vision style): `out["blocks"][i]` is block
i's output [B, T, D], so "the output of block N" is a lookup. Matches timm's `VisionTransformer` numerics:
LayerNorm eps 1e-6, fused qkv (rows q | k | v, each by head), scale head_dim**-0.5, exact erf GELU.
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class ViTConfig:
    width: int
    depth: int
    heads: int
    mlp: int
    patch: int = 14
    image: int = 224
    channels: int = 3
    num_cls: int = 1  # 1 for DINOv2 (CLS token), 0 for SigLIP
    num_registers: int = 0  # 4 for DINOv2-reg4
    layerscale: bool = False  # DINOv2
    map_head: bool = False  # SigLIP's attention-pool head (never used by the features)
    ln_eps: float = 1e-6
    conv_stem: tuple[int, ...] = ()  # channels of 2x2 stride-2 convolutions (LayerNorm, GELU) before the patch
    #                                   embedding (a hierarchical patchify: a finer map for keypoints, matmul-cheap on
    #                                   a CPU where overlapping 3x3 convolutions were 4x slower); each halves the kernel

    def __post_init__(self):
        if self.patch % (2 ** len(self.conv_stem)):
            raise ValueError(f"patch {self.patch} must divide by 2 ** {len(self.conv_stem)} conv-stem layers")

    @property
    def grid(self) -> int:
        return self.image // self.patch

    @property
    def num_prefix(self) -> int:
        return self.num_cls + self.num_registers


class Attention(nn.Module):
    width: int
    heads: int
    dtype: jnp.dtype = jnp.float32

    @nn.compact
    def __call__(self, x):
        b, t, d = x.shape
        hd = d // self.heads
        qkv = nn.Dense(3 * d, dtype=self.dtype, name="qkv")(x).reshape(b, t, 3, self.heads, hd)
        q, k, v = qkv[:, :, 0], qkv[:, :, 1], qkv[:, :, 2]  # [B, T, H, hd]
        y = jax.nn.dot_product_attention(q, k, v, scale=hd**-0.5)
        return nn.Dense(d, dtype=self.dtype, name="proj")(y.reshape(b, t, d))


class Mlp(nn.Module):
    """fc1 -> exact GELU -> fc2 (timm's `Mlp`)."""

    hidden: int
    out: int
    dtype: jnp.dtype = jnp.float32

    @nn.compact
    def __call__(self, x):
        x = nn.gelu(nn.Dense(self.hidden, dtype=self.dtype, name="fc1")(x), approximate=False)
        return nn.Dense(self.out, dtype=self.dtype, name="fc2")(x)


class Block(nn.Module):
    cfg: ViTConfig
    dtype: jnp.dtype = jnp.float32

    @nn.compact
    def __call__(self, x):
        c = self.cfg
        ls = lambda name: (self.param(name, nn.initializers.constant(1e-5), (c.width,))
                           if c.layerscale else 1.0)
        y = nn.LayerNorm(c.ln_eps, dtype=self.dtype, name="norm1")(x)
        x = x + ls("ls1") * Attention(c.width, c.heads, self.dtype, name="attn")(y)
        y = Mlp(c.mlp, c.width, self.dtype, name="mlp")(nn.LayerNorm(c.ln_eps, dtype=self.dtype, name="norm2")(x))
        return x + ls("ls2") * y


class MAPHead(nn.Module):
    """Multihead attention pooling with a learned probe (SigLIP's `attn_pool`)."""

    cfg: ViTConfig
    dtype: jnp.dtype = jnp.float32

    @nn.compact
    def __call__(self, x):
        c = self.cfg
        b, t, d = x.shape
        hd = d // c.heads
        probe = self.param("probe", nn.initializers.normal(0.02), (1, 1, d))
        q = nn.Dense(d, dtype=self.dtype, name="q")(jnp.broadcast_to(probe, (b, 1, d))).reshape(b, 1, c.heads, hd)
        kv = nn.Dense(2 * d, dtype=self.dtype, name="kv")(x).reshape(b, t, 2, c.heads, hd)
        y = jax.nn.dot_product_attention(q, kv[:, :, 0], kv[:, :, 1], scale=hd**-0.5).reshape(b, 1, d)
        y = nn.Dense(d, dtype=self.dtype, name="proj")(y)
        z = Mlp(c.mlp, d, self.dtype, name="mlp")(nn.LayerNorm(c.ln_eps, dtype=self.dtype, name="norm")(y))
        return (y + z)[:, 0]


STEM_ONLY = -1  # ViT.stop_after: return the convolutional stem's map


class ViT(nn.Module):
    """pixels [B, H, W, C] (normalized) -> (final-normed tokens [B, T, D], {"blocks": [...], "pooled"?})."""

    cfg: ViTConfig
    dtype: jnp.dtype = jnp.float32
    stop_after: int | None = None  # run blocks 0..stop_after only (features need depth-2): saves compute;
    #                                STEM_ONLY: the convolutional stem's output map alone

    @nn.compact
    def __call__(self, pixels, mask=None):
        """mask [B, grid * grid] bool (masked image modelling, `irr_jax.pretraining`): those patches' embeddings are
        replaced by a learned "mask_token" (a parameter that exists only in params initialized with a mask)."""
        c = self.cfg
        for i, ch in enumerate(c.conv_stem):
            pixels = nn.Conv(ch, (2, 2), (2, 2), padding="VALID", dtype=self.dtype, name=f"stem_conv_{i}")(pixels)
            pixels = nn.gelu(nn.LayerNorm(c.ln_eps, dtype=self.dtype, name=f"stem_norm_{i}")(pixels),
                             approximate=False)
        if self.stop_after == STEM_ONLY:  # the convolutional stem's map [B, h, w, C] alone
            return pixels, {"blocks": []}
        kernel = c.patch // 2 ** len(c.conv_stem)
        x = nn.Conv(c.width, (kernel, kernel), (kernel, kernel), padding="VALID", dtype=self.dtype,
                    name="patch_embed")(pixels)
        b = x.shape[0]
        x = x.reshape(b, -1, c.width)  # row-major over (H, W), as timm's flatten(2)
        if mask is not None:
            token = self.param("mask_token", nn.initializers.normal(0.02), (1, 1, c.width))
            x = jnp.where(mask[..., None], token.astype(x.dtype), x)
        pos = self.param("pos_embed", nn.initializers.normal(0.02), (1, c.grid * c.grid, c.width))
        x = x + pos.astype(x.dtype)
        prefix = []
        if c.num_cls:
            prefix.append(jnp.broadcast_to(self.param("cls_token", nn.initializers.zeros, (1, 1, c.width)),
                                           (b, 1, c.width)))
        if c.num_registers:
            prefix.append(jnp.broadcast_to(
                self.param("reg_token", nn.initializers.normal(0.02), (1, c.num_registers, c.width)),
                (b, c.num_registers, c.width)))
        x = jnp.concatenate([p.astype(x.dtype) for p in prefix] + [x], axis=1)
        out = {"blocks": []}
        last = c.depth - 1 if self.stop_after is None else self.stop_after
        for i in range(last + 1):
            x = Block(c, self.dtype, name=f"blocks_{i}")(x)
            out["blocks"].append(x)
        if self.stop_after is not None:
            return x, out
        x = nn.LayerNorm(c.ln_eps, dtype=self.dtype, name="norm")(x)
        if c.map_head:
            out["pooled"] = MAPHead(c, self.dtype, name="attn_pool")(x)
        return x, out
