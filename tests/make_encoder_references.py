"""Write the encoder port's parity references (tests/data/encoder_references.npz) from timm and transformers.

    pip install -e ".[test,parity]"
    python tests/make_encoder_references.py --overwrite      # after a timm / transformers change, or of this file

It lives in tests/ (scripts/ holds its cap of 10 files). It builds the tiny random-init models tests/test_encoders.py
compared against when it imported torch (the same constructors, seeds and LayerScale / token randomisation; to keep
the file under 1 MB, one timm SigLIP, seed 1 as the fused test's was, serves every timm SigLIP check, and one input
image, seed 1, every comparison), rounds their weights to bfloat16 (the stored values are then exact at half the
size; OpenVLA's checkpoints are bf16 too), and stores
the state dicts, the input images, timm's / transformers' features at the blocks the tests compare, timm's
parameter counts of the full-size models, and the full-width (depth 4) models' features on NumPy-defined weights
(`_encoder_refs.full_size_state`). `pytest -m parity tests/test_encoder_references.py` rebuilds all of it in
memory and checks it equals the stored file. No weights are downloaded.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import warnings

import numpy as np
import timm
import timm.models.vision_transformer as timm_vit
import torch
import transformers
from timm.models.vision_transformer import VisionTransformer

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from _encoder_refs import (  # noqa: E402
    FULL_DEPTH,
    FULL_SIZE,
    FULL_TOKENS,
    REFERENCES,
    digest,
    full_size_image,
    full_size_state,
    to_bf16_bits,
)

warnings.filterwarnings("ignore", category=FutureWarning)
IMAGE_SEED = 1  # the tiny models' input: np.random.default_rng(1).normal, [2, 56, 56, 3]
FULL_SEEDS = {"vit_large_patch14_reg4_dinov2": 10, "vit_so400m_patch14_siglip_224": 11}


def randomise(m, seed=0):
    """LayerScale, tokens, position embedding and the MAP probe from N(0, 0.2^2) (timm's init leaves them ~0)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for n, p in m.named_parameters():
            if any(s in n for s in ("gamma", "token", "pos_embed", "latent")):
                p.copy_(0.2 * torch.randn(p.shape, generator=g))
    return m.eval()


def tiny_timm(kind: str, seed=0, img_size=56):
    torch.manual_seed(seed)
    if kind == "dino":
        m = VisionTransformer(img_size=img_size, patch_size=14, embed_dim=32, depth=4, num_heads=2, mlp_ratio=2,
                              init_values=1e-5, reg_tokens=4, no_embed_class=True, num_classes=0)
    else:
        m = VisionTransformer(img_size=img_size, patch_size=14, embed_dim=48, depth=5, num_heads=4, mlp_ratio=2,
                              class_token=False, global_pool="map", num_classes=0)
    return randomise(m, seed)


def tiny_hf():
    """transformers' DINOv2-with-registers and SigLIP vision towers at the tiny presets' sizes."""
    torch.manual_seed(0)
    dcfg = transformers.Dinov2WithRegistersConfig(
        hidden_size=32, num_hidden_layers=4, num_attention_heads=2, mlp_ratio=2, image_size=56,
        patch_size=14, num_register_tokens=4, layerscale_value=0.3, hidden_act="gelu")
    scfg = transformers.SiglipVisionConfig(hidden_size=48, num_hidden_layers=5, num_attention_heads=4,
                                           intermediate_size=96, image_size=56, patch_size=14, hidden_act="gelu")
    models = (transformers.Dinov2WithRegistersModel(dcfg), transformers.SiglipVisionModel(scfg))
    for model in models:  # in this order: the second draws from the global generator after the first
        randomise(model)
        with torch.no_grad():
            for n, p in model.named_parameters():
                if "lambda1" in n or "position" in n or "probe" in n:
                    p.copy_(0.3 * torch.randn_like(p))
    return models


def round_bf16(m):
    with torch.no_grad():
        for v in m.state_dict().values():
            if v.is_floating_point():
                v.copy_(v.to(torch.bfloat16).float())
    return m


def state(m) -> dict[str, np.ndarray]:
    return {k: v.detach().float().numpy() for k, v in m.state_dict().items()}


def nchw(x: np.ndarray):
    return torch.from_numpy(x).permute(0, 3, 1, 2)


def timm_features(m, x: np.ndarray, block: int) -> np.ndarray:
    with torch.no_grad():
        return m.get_intermediate_layers(nchw(x), n=[block])[0].numpy()


def timm_depth(name: str) -> int:
    """The full model's depth as timm's entry point sets it (read off its call, nothing built)."""
    seen = {}

    class Stop(Exception):
        pass

    def capture(variant, pretrained=False, **kwargs):
        seen.update(kwargs)
        raise Stop

    original = timm_vit._create_vision_transformer
    timm_vit._create_vision_transformer = capture
    try:
        timm.create_model(name, pretrained=False)
    except Stop:
        pass
    finally:
        timm_vit._create_vision_transformer = original
    return int(seen["depth"])


def build() -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, meta): everything the .npz holds, built in memory."""
    torch.backends.cuda.matmul.allow_tf32 = False
    arrays: dict[str, np.ndarray] = {}
    meta: dict = {"versions": {"torch": torch.__version__, "timm": timm.__version__,
                               "transformers": transformers.__version__, "numpy": np.__version__},
                  "state_keys": {}, "full_size": {}}

    def store(model: str, m, keys=None):
        sd = state(m)
        keys = list(sd) if keys is None else keys
        meta["state_keys"][model] = keys
        for k in keys:
            arrays[f"sd/{model}/{k}"] = to_bf16_bits(sd[k])

    x = arrays["x"] = np.random.default_rng(IMAGE_SEED).normal(size=(2, 56, 56, 3)).astype(np.float32)

    # timm naming, every block the tests compare (0, the tap, 3); the same two models make the fused OpenVLA
    # directory (each at its own second-to-last block: DINOv2 2 of 4, SigLIP 3 of 5), the bad-checkpoint and the
    # bf16 tests. SigLIP from seed 1: from seed 0 its patch embedding's first 32 filters would be DINOv2's (the
    # same stream draws both), and a fused loader that swapped them could pass.
    dino, siglip = round_bf16(tiny_timm("dino", 0)), round_bf16(tiny_timm("siglip", 1))
    store("timm_dino", dino)
    store("timm_siglip", siglip)
    for block in (0, 2, 3):
        arrays[f"ref/timm_dino/block{block}"] = timm_features(dino, x, block)
    for block in (0, 3):
        arrays[f"ref/timm_siglip/block{block}"] = timm_features(siglip, x, block)

    # a DINOv2 trained at 84 px (a 6 x 6 position grid): only its position embedding differs from timm_dino's
    store("timm_dino_84", round_bf16(tiny_timm("dino", 0, img_size=84)), keys=["pos_embed"])

    # transformers naming: hidden_states[block + 1] is block `block`'s output; DINOv2's prefix is CLS + 4 registers
    for (name, prefix, block), model in zip((("hf_dino", 5, 2), ("hf_siglip", 0, 3)), tiny_hf(), strict=True):
        model = round_bf16(model.eval())
        store(name, model)
        with torch.no_grad():
            hs = model(pixel_values=nchw(x), output_hidden_states=True)
        arrays[f"ref/{name}"] = hs.hidden_states[block + 1][:, prefix:].numpy()

    # full size: timm's parameter count of the full models (linear in depth: two shallow models give it exactly),
    # and the features at full width, heads, patch, tokens and resolution with the depth cut to 4 blocks
    image = full_size_image()
    for timm_name, _ in FULL_SIZE:
        depth = timm_depth(timm_name)
        counts = [sum(p.numel() for p in timm.create_model(timm_name, pretrained=False, num_classes=0, img_size=224,
                                                            depth=d).parameters()) for d in (2, 3)]
        m = timm.create_model(timm_name, pretrained=False, num_classes=0, img_size=224, depth=FULL_DEPTH).eval()
        layout = [[k, list(v.shape)] for k, v in m.state_dict().items()]
        weights = full_size_state(layout, FULL_SEEDS[timm_name])
        m.load_state_dict({k: torch.from_numpy(v) for k, v in weights.items()}, strict=True)
        arrays[f"ref/full/{timm_name}"] = timm_features(m, image, FULL_DEPTH - 2)[:, FULL_TOKENS]
        meta["full_size"][timm_name] = {
            "depth": depth, "params_at_depth_2_3": counts, "params": counts[0] + (depth - 2) * (counts[1] - counts[0]),
            "seed": FULL_SEEDS[timm_name], "layout": layout,
            "digest": digest([image, *(weights[k] for k, _ in layout)])}
        del m, weights
    return arrays, meta


def write(path: pathlib.Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=REFERENCES, type=pathlib.Path,
                    help="the .npz to write (default: tests/data/encoder_references.npz, beside this script)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing file")
    args = ap.parse_args(argv)
    out = args.out
    if out.exists() and not args.overwrite:
        print(f"{out} exists: pass --overwrite to replace it", file=sys.stderr)
        return 2
    arrays, meta = build()
    write(out, arrays, meta)
    print(f"{out}: {out.stat().st_size:,} bytes, {len(arrays)} arrays "
          f"(torch {meta['versions']['torch']}, timm {meta['versions']['timm']}, "
          f"transformers {meta['versions']['transformers']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
