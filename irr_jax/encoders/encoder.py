"""OpenVLA's frozen visual encoder phi: presets, preprocessing, patch features and the pooled embedding z (eq. 1).

    enc = irr_jax.encoders.create("dinosiglip_224")
    params = enc.load("/path/to/openvla-7b", naming="openvla")     # or enc.init(rng) for random weights
    pixels = enc.preprocess(images_uint8)                           # [B, 224, 224, 6]
    feats = enc.features(params, pixels)                            # [B, 256, 2176] (DINOv2 first)
    z = enc.embed(params, pixels, pooling="mean")                   # [B, 2176], L2-normalized (eq. 1)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.encoders.embedding import EmbeddingSpec, normalize
from irr_jax.encoders.vit import STEM_ONLY, ViT, ViTConfig

DINO_MEAN, DINO_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)
SIGLIP_MEAN, SIGLIP_STD = (0.5, 0.5, 0.5), (0.5, 0.5, 0.5)


def _dino(width, depth, heads, mlp, image=224, patch=14):
    return ViTConfig(width, depth, heads, mlp, patch=patch, image=image, num_cls=1, num_registers=4,
                     layerscale=True)


def _cell(width, depth, heads, mlp, image=96, patch=12, conv_stem=()):
    """The cell's own encoders: DINOv2's tokens (CLS + 4 registers) without LayerScale, whose 1e-5 initial scale
    suits long schedules of large models, not a small ViT trained from scratch in minutes."""
    return ViTConfig(width, depth, heads, mlp, patch=patch, image=image, num_cls=1, num_registers=4,
                     layerscale=False, conv_stem=conv_stem)


def _siglip(width, depth, heads, mlp, image=224, patch=14):
    return ViTConfig(width, depth, heads, mlp, patch=patch, image=image, num_cls=0, map_head=True)


# name -> branches (name, config, normalization); the fused preset concatenates its branches' channels.
PRESETS: dict[str, tuple[tuple[str, ViTConfig, tuple, tuple], ...]] = {
    "dinov2_vits14_reg4": (("dino", _dino(384, 12, 6, 1536), DINO_MEAN, DINO_STD),),
    "dinov2_vitb14_reg4": (("dino", _dino(768, 12, 12, 3072), DINO_MEAN, DINO_STD),),
    "dinov2_vitl14_reg4": (("dino", _dino(1024, 24, 16, 4096), DINO_MEAN, DINO_STD),),
    "siglip_so400m14_224": (("siglip", _siglip(1152, 27, 16, 4304), SIGLIP_MEAN, SIGLIP_STD),),
    "dinosiglip_224": (("dino", _dino(1024, 24, 16, 4096), DINO_MEAN, DINO_STD),
                       ("siglip", _siglip(1152, 27, 16, 4304), SIGLIP_MEAN, SIGLIP_STD)),
    # the visual base policy's own encoder (phi of the simulated cell): a small DINOv2-style ViT (CLS + 4 registers)
    # at 96 px with 12 px patches (an 8 x 8 grid, so the 2 x 2 and 4 x 4 poolings apply), trained from
    # scratch on the project's demonstrations by `irr-jax train-base` (141 samples/s of training on
    # the 2-core CPU, against 50 with 8 px patches)
    "vit_cell96_p12": (("dino", _cell(128, 6, 4, 256), DINO_MEAN, DINO_STD),),
    "vit_cell96_p12_small": (("dino", _cell(64, 4, 2, 128), DINO_MEAN, DINO_STD),),
    # the small one with a convolutional stem (two 2x2 stride-2 convs to a 24 x 24 map, then 3 x 3 patches of it:
    # the same 8 x 8 grid); the policy can read keypoints off the 24 x 24 map, 4 px cells where the patches are 12
    "vit_cell96_p12_conv_small": (("dino", _cell(64, 4, 2, 128, conv_stem=(24, 48)), DINO_MEAN, DINO_STD),),
    # 96 px with 8 px patches (a 12 x 12 grid): patches of about 8 cm on the table instead of 12
    "vit_cell96_p8_small": (("dino", _cell(64, 4, 2, 128, patch=8), DINO_MEAN, DINO_STD),),
    # the pretrained backbone's architecture (`irr-jax pretrain`, assets/backbones): DINOv2-reg4 tokens at 96 px with
    # 12 px patches (pi_0's resolution and grid), 128 wide, 8 blocks: 1.6 M parameters (6.3 MB), as wide as the
    # repository's size allows (a ViT-S/14's 87 MB of float32 weights exceeds what the device carry holds)
    "vit_cell96_p12_medium": (("dino", _cell(128, 8, 4, 512), DINO_MEAN, DINO_STD),),
    # 128 px with 8 px patches (a 16 x 16 grid): the cube spans about a patch; a GPU-sized schedule
    "vit_cell128_p8": (("dino", _cell(192, 6, 3, 768, image=128, patch=8), DINO_MEAN, DINO_STD),),
    # tiny configs of the same architectures, for tests; the SigLIP branch is deeper than the DINOv2 one, as in
    # the full fused preset (27 vs 24 blocks), so each branch's own tap is exercised
    "tiny_dinov2": (("dino", _dino(32, 4, 2, 64, image=56), DINO_MEAN, DINO_STD),),
    "tiny_conv_stem": (("dino", _cell(32, 3, 2, 64, image=56, patch=8, conv_stem=(8, 16)), DINO_MEAN, DINO_STD),),
    "tiny_siglip": (("siglip", _siglip(48, 5, 4, 96, image=56), SIGLIP_MEAN, SIGLIP_STD),),
    "tiny_dinosiglip": (("dino", _dino(32, 4, 2, 64, image=56), DINO_MEAN, DINO_STD),
                        ("siglip", _siglip(48, 5, 4, 96, image=56), SIGLIP_MEAN, SIGLIP_STD)),
}
POOLINGS = ("mean", "cls", "grid2x2", "grid4x4", "grid2x2+4x4", "max")
POOLED_CELLS = {"mean": 1, "cls": 1, "grid2x2": 4, "grid4x4": 16, "grid2x2+4x4": 20, "max": 1}  # d = cells x width


@dataclasses.dataclass(frozen=True)
class Encoder:
    name: str
    branches: tuple[tuple[str, ViTConfig, tuple, tuple], ...]
    dtype: jnp.dtype = jnp.float32

    @property
    def image_size(self) -> int:
        return self.branches[0][1].image

    @property
    def channels(self) -> int:
        return 3 * len(self.branches)

    @property
    def dim(self) -> int:
        return sum(c.width for _, c, _, _ in self.branches)

    @property
    def taps(self) -> tuple[int, ...]:
        """OpenVLA's feature block of each branch: its own second-to-last block (index depth - 2), e.g. 22 for
        DINOv2 ViT-L/14 (24 blocks) and 25 for SigLIP So400m/14 (27 blocks) in the fused preset."""
        return tuple(cfg.depth - 2 for _, cfg, _, _ in self.branches)

    def _module(self, cfg: ViTConfig, stop_after: int | None = None) -> ViT:
        return ViT(cfg, self.dtype, stop_after)

    def init(self, rng: jax.Array) -> dict:
        params = {}
        for (name, cfg, _, _), key in zip(self.branches, jax.random.split(rng, len(self.branches)), strict=True):
            x = jnp.zeros((1, cfg.image, cfg.image, cfg.channels))
            params[name] = jax.jit(self._module(cfg).init)(key, x)["params"]  # compiled: 2x faster than eager
        return params

    def _split(self, pixels: jax.Array):
        want = (self.image_size, self.image_size, self.channels)
        if pixels.ndim != 4 or pixels.shape[1:] != want:
            raise ValueError(f"pixels must be [B, {want[0]}, {want[1]}, {want[2]}] for {self.name}, got {pixels.shape}")
        return [pixels[..., 3 * i:3 * i + 3] for i in range(len(self.branches))]

    def _blocks(self, block: int | Sequence[int] | None) -> tuple[int, ...]:
        """Per-branch block indices: None -> `taps`; an int -> that block in every branch; a sequence -> one each."""
        if block is None:
            return self.taps
        blocks = (block,) * len(self.branches) if isinstance(block, int | np.integer) else tuple(block)
        if len(blocks) != len(self.branches):
            raise ValueError(f"{self.name} has {len(self.branches)} branches; got blocks {blocks}")
        for (name, cfg, _, _), b in zip(self.branches, blocks, strict=True):
            if not 0 <= int(b) < cfg.depth:
                raise ValueError(f"block {b} out of range for {name} (depth {cfg.depth}: 0..{cfg.depth - 1})")
        return tuple(int(b) for b in blocks)

    def block_outputs(self, params: dict, pixels: jax.Array, block: int | Sequence[int] | None = None
                      ) -> list[jax.Array]:
        """Each branch's output of its block (all tokens, no final norm): [B, T_branch, D_branch]. `block`: None
        (each branch's `taps`), one index for every branch, or one index per branch."""
        outs = []
        blocks = self._blocks(block)
        for (name, cfg, _, _), x, b in zip(self.branches, self._split(pixels), blocks, strict=True):
            _, inter = self._module(cfg, stop_after=b).apply({"params": params[name]}, x.astype(self.dtype))
            outs.append(inter["blocks"][b])
        return outs

    def features(self, params: dict, pixels: jax.Array, block: int | Sequence[int] | None = None) -> jax.Array:
        """Patch features [B, 256, D] by the OpenVLA definition: each branch's own block depth-2 output (`taps`),
        prefix tokens dropped, branches concatenated along channels (DINOv2 first). `block` as in
        `block_outputs`."""
        outs = self.block_outputs(params, pixels, block)
        feats = [o[:, cfg.num_prefix:] for o, (_, cfg, _, _) in zip(outs, self.branches, strict=True)]
        return jnp.concatenate(feats, axis=-1).astype(jnp.float32)

    def stem_features(self, params: dict, pixels: jax.Array) -> jax.Array:
        """The convolutional stem's map [B, h, w, C] (stride 2 per stem layer) of a one-branch preset with a stem:
        a finer grid than the patches, for spatial keypoints."""
        if len(self.branches) != 1:
            raise ValueError(f"stem features need a one-branch encoder; {self.name} has {len(self.branches)}")
        name, cfg, _, _ = self.branches[0]
        if not cfg.conv_stem:
            raise ValueError(f"{self.name} has no convolutional stem (ViTConfig.conv_stem)")
        x, _ = self._module(cfg, stop_after=STEM_ONLY).apply({"params": params[name]},
                                                             self._split(pixels)[0].astype(self.dtype))
        return x.astype(jnp.float32)

    def preprocess(self, images: jax.Array) -> jax.Array:
        """uint8 [B, H, W, 3] -> normalized float32 [B, S, S, 3 x branches]: "resize-naive" bicubic resize with
        antialias to S, / 255, then each branch's mean / std (stacked, DINOv2 first)."""
        images = jnp.asarray(images)
        if images.ndim != 4 or images.shape[-1] != 3:
            raise ValueError(f"images must be [B, H, W, 3], got {images.shape}")
        s = self.image_size
        x = images.astype(jnp.float32)
        if x.shape[1:3] != (s, s):
            x = jax.image.resize(x, (x.shape[0], s, s, 3), "bicubic", antialias=True)
        x = jnp.clip(x, 0.0, 255.0) / 255.0
        return jnp.concatenate([(x - jnp.asarray(m)) / jnp.asarray(sd) for _, _, m, sd in self.branches], -1)

    def embed(self, params: dict, pixels: jax.Array, pooling: str = "mean", eps: float = 1e-6) -> jax.Array:
        """Eq. 1: z = P(phi(o)) / (||P(phi(o))|| + eps) with pooling P (see `pool`)."""
        return normalize(pool(self, params, pixels, pooling), eps)

    def embed_features(self, feats: jax.Array, pooling: str = "mean", eps: float = 1e-6) -> jax.Array:
        """Eq. 1 on patch features [B, N, D] already computed by `features` (no second encoder pass): equal to
        `embed` of the images they came from, for every pooling but "cls"."""
        return normalize(pool_features(self, feats, pooling), eps)

    def spec(self, params: dict, pooling: str = "mean", eps: float = 1e-6) -> EmbeddingSpec:
        """The record to store with embeddings made by `embed(params, ..., pooling, eps)`."""
        if pooling not in POOLINGS:
            raise ValueError(f"unknown pooling {pooling!r}; choose one of {POOLINGS}")
        dim = self.dim * POOLED_CELLS[pooling]
        return EmbeddingSpec(self.name, params_hash(params), pooling, "resize-naive-bicubic-antialias",
                             self.image_size, eps, dim)

    def load(self, source, naming: str = "openvla") -> dict:
        """Params from a checkpoint (see `irr_jax.encoders.loading`); naming "openvla", "timm", "hf", "native"."""
        from irr_jax.encoders.loading import load_params

        return load_params(self, source, naming)

    def save(self, params: dict, path) -> None:
        """Native safetensors for fast reloads: `load(path, naming="native")`."""
        from irr_jax.encoders.loading import save_native

        save_native(params, path)


def pool(enc: Encoder, params: dict, pixels: jax.Array, pooling: str) -> jax.Array:
    """P of eq. 1 on the OpenVLA features: "mean" over patch tokens; "cls" (DINOv2 branches' CLS token at the
    feature block); "gridNxN": mean over each cell of an N x N grid of the 16 x 16 patches, cells concatenated;
    "grid2x2+4x4" both grids concatenated; "max": each channel's largest value over the patch tokens (global max
    pooling: blind to where, like "mean", but a feature that fires on a few patches only, an object's, keeps its
    full strength instead of being averaged away with the rest of the image)."""
    if pooling not in POOLINGS:
        raise ValueError(f"unknown pooling {pooling!r}; choose one of {POOLINGS}")
    if pooling == "cls":
        outs = enc.block_outputs(params, pixels)
        if any(cfg.num_cls == 0 for _, cfg, _, _ in enc.branches):
            raise ValueError(f"pooling 'cls' needs a CLS token in every branch; {enc.name} has a SigLIP branch")
        return jnp.concatenate([o[:, 0] for o in outs], -1)
    return pool_features(enc, enc.features(params, pixels), pooling)


def pool_features(enc: Encoder, f: jax.Array, pooling: str) -> jax.Array:
    """P of eq. 1 on patch features f [B, N, D] that `enc.features` already computed (every pooling but "cls", which
    reads the CLS token instead): a consumer that has run the encoder for its own use (the visual base policy) gets
    z from the same pass."""
    if pooling not in POOLINGS or pooling == "cls":
        raise ValueError(f"pooling of computed patch features must be one of "
                         f"{tuple(p for p in POOLINGS if p != 'cls')}, got {pooling!r}")
    if pooling == "mean":
        return f.mean(axis=1)
    if pooling == "max":
        return f.max(axis=1)
    g = enc.branches[0][1].grid
    grid = f.reshape(f.shape[0], g, g, f.shape[-1])
    cells = []
    for n in ((2,) if pooling == "grid2x2" else (4,) if pooling == "grid4x4" else (2, 4)):
        if g % n:
            raise ValueError(f"a {g} x {g} patch grid does not split into {n} x {n} cells")
        c = grid.reshape(f.shape[0], n, g // n, n, g // n, f.shape[-1]).mean(axis=(2, 4))
        cells.append(c.reshape(f.shape[0], -1))
    return jnp.concatenate(cells, -1)


def create(name: str, dtype=jnp.float32) -> Encoder:
    if name not in PRESETS:
        raise ValueError(f"unknown encoder {name!r}; presets: {', '.join(PRESETS)}")
    return Encoder(name, PRESETS[name], dtype)


def params_hash(params: Mapping) -> str:
    """SHA-256 of all parameter bytes in key order: the `weights_hash` recorded with every embedding set."""
    import hashlib

    h = hashlib.sha256()
    for path, leaf in sorted(jax.tree_util.tree_flatten_with_path(params)[0], key=lambda kv: str(kv[0])):
        h.update(str(path).encode())
        h.update(np.asarray(leaf, np.float32).tobytes())
    return h.hexdigest()[:16]
