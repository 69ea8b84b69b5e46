"""Encoder throughput in bf16: Flax vs timm (PyTorch, SDPA, torch.compile where it works), JSON.

    irr-jax bench encoder --quick      # tiny CPU version, same keys
    irr-jax bench encoder              # GPU: ViT-S/14-reg4, ViT-L/14-reg4, So400m/14, fused

Images/s at batch 256 and at the best of a few batches; the FLOP floor counts 2 x params-in-matmuls x tokens
plus attention (4 T^2 D per block) up to the feature block, over the bf16 matrix rate measured in the run.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from irr_jax.encoders import create
from irr_jax.perf.timing import median_seconds


def flops_per_image(enc) -> float:
    total = 0.0
    for (_, c, _, _), tap in zip(enc.branches, enc.taps, strict=True):
        t = c.grid**2 + c.num_prefix
        per_block = 2 * t * (4 * c.width**2 + 2 * c.width * c.mlp) + 4 * t * t * c.width
        total += 2 * c.grid**2 * c.patch**2 * c.channels * c.width + (tap + 1) * per_block
    return total


def bench_flax(name: str, batch: int) -> float:
    enc = create(name, dtype=jnp.bfloat16)
    params = jax.tree.map(lambda p: p.astype(jnp.bfloat16), enc.init(jax.random.PRNGKey(0)))
    x = jax.random.normal(jax.random.PRNGKey(1), (batch, enc.image_size, enc.image_size, enc.channels))
    f = jax.jit(enc.features)
    return batch / median_seconds(f, params, x)


def bench_torch(name: str, batch: int) -> dict:
    try:
        import torch
        from timm.models.vision_transformer import VisionTransformer
    except ImportError as e:  # the Flax columns still come; the torch one names what to install
        return {"images_per_s": None, "error": f"{e} (the torch column needs the parity extra: "
                                               "pip install -e \".[parity]\")"}

    dev = "cuda" if torch.cuda.is_available() else "cpu"

    def build(c):  # the same architecture as our preset, random init
        kw = dict(init_values=1e-5, reg_tokens=c.num_registers, no_embed_class=True) if c.num_cls else dict(
            class_token=False, global_pool="map")
        return VisionTransformer(img_size=c.image, patch_size=c.patch, embed_dim=c.width, depth=c.depth,
                                 num_heads=c.heads, mlp_ratio=c.mlp / c.width, num_classes=0, **kw)

    models = [build(c).to(dev, torch.bfloat16).eval() for _, c, _, _ in create(name).branches]
    depth = [len(m.blocks) for m in models]

    def run(x):
        return [m.get_intermediate_layers(x, n=[d - 2])[0] for m, d in zip(models, depth, strict=True)]

    compiled = "no"
    fn = run
    if dev == "cuda":
        try:
            fn = torch.compile(run)
            compiled = "yes"
        except Exception:  # noqa: BLE001
            fn = run
    size = create(name).image_size
    x = torch.randn(batch, 3, size, size, device=dev, dtype=torch.bfloat16)
    with torch.no_grad():
        for _ in range(2):
            fn(x)
        if dev == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        for _ in range(5):
            fn(x)
        if dev == "cuda":
            torch.cuda.synchronize()
    return {"images_per_s": batch * 5 / (time.perf_counter() - t0), "compiled": compiled}


def bf16_rate() -> float:
    a = jax.random.normal(jax.random.PRNGKey(0), (4096, 4096), jnp.bfloat16)
    return 2 * 4096**3 / median_seconds(jax.jit(lambda x: x @ x), a)
