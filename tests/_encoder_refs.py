"""The stored encoder references (tests/data/encoder_references.npz), read without torch, timm or transformers.

Written by `tests/make_encoder_references.py` (that script needs the `parity` extra); read by
`tests/test_encoders.py` (no torch) and checked against a fresh build by `tests/test_encoder_references.py`
(`pytest -m parity`). One .npz: the tiny models' state dicts as bfloat16 bits (uint16; their weights are rounded
to bfloat16 before the references are computed, so the stored values are exact), the input images, the reference
features per block, and a JSON "meta" entry (library versions, timm's full-size parameter counts, the layout of
the full-width models, digests).

The full-width models (ViT-L/14-reg4 and So400m/14 cut to 4 blocks, ~200 MB of float32 each) are not stored: their
weights and image are defined here from NumPy's PCG64 stream (`full_size_state`, `full_size_image`), the script
loads the same values into timm, and the file holds timm's features at a few tokens and a digest of the values.
"""

from __future__ import annotations

import hashlib
import json
import pathlib

import ml_dtypes
import numpy as np

REFERENCES = pathlib.Path(__file__).parent / "data" / "encoder_references.npz"
FULL_SIZE = (("vit_large_patch14_reg4_dinov2", "dinov2_vitl14_reg4"), ("vit_so400m_patch14_siglip_224",
                                                                         "siglip_so400m14_224"))
FULL_DEPTH = 4  # the full-width models' depth cut (depth only repeats the block); their tap is block 2
FULL_TOKENS = np.array([0, 7, 15, 17, 60, 119, 136, 195, 240, 255])  # of 256: corners, edges, middle


def to_bf16_bits(a: np.ndarray) -> np.ndarray:
    """float32 values that are exact in bfloat16 -> their uint16 bit patterns (what the .npz holds)."""
    b = np.asarray(a, np.float32).astype(ml_dtypes.bfloat16)
    if not np.array_equal(b.astype(np.float32), a):
        raise ValueError("values are not bfloat16-exact")
    return b.view(np.uint16)


def from_bf16_bits(bits: np.ndarray) -> np.ndarray:
    return np.asarray(bits, np.uint16).view(ml_dtypes.bfloat16)


class References:
    """Access to the stored file: `state(model)` float32 state dict, `bf16_state(model)`, `[key]`, `meta`."""

    def __init__(self, path: pathlib.Path | str = REFERENCES):
        self.path = pathlib.Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path} missing: python tests/make_encoder_references.py writes it "
                                    "(needs the parity extra)")
        with np.load(self.path, allow_pickle=False) as z:
            self.arrays = {k: z[k] for k in z.files}
        self.meta = json.loads(str(self.arrays.pop("meta")))

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]

    def bf16_state(self, model: str) -> dict[str, np.ndarray]:
        """The state dict as stored, in ml_dtypes bfloat16 (the order the script wrote it, timm's order)."""
        return {k: from_bf16_bits(self.arrays[f"sd/{model}/{k}"]) for k in self.meta["state_keys"][model]}

    def state(self, model: str) -> dict[str, np.ndarray]:
        return {k: v.astype(np.float32) for k, v in self.bf16_state(model).items()}


def full_size_state(layout: list[tuple[str, list[int]]], seed: int) -> dict[str, np.ndarray]:
    """A full-width model's weights from NumPy alone: uniform on [-1, 1) (PCG64's `random`, a stable stream) in
    the state dict's order, scaled per tensor: matrices and convolutions by sqrt(3 / fan_in) (unit-variance
    outputs), norm weights 1 + 0.5 u, LayerScale 0.2 u, tokens / position / probe 0.5 u, biases 0.2 u (nonzero,
    unlike timm's init, so a bias wired to the wrong place shows)."""
    rng = np.random.default_rng(seed)
    out = {}
    for name, shape in layout:
        u = rng.random(tuple(shape), dtype=np.float32) * np.float32(2) - np.float32(1)
        leaf = name.rsplit(".", 1)[-1]
        if leaf == "weight" and len(shape) >= 2:
            s = np.float32(np.sqrt(3.0 / np.prod(shape[1:])))
            out[name] = u * s
        elif leaf == "weight" and "norm" in name:
            out[name] = np.float32(1) + np.float32(0.5) * u
        elif leaf in ("gamma", "scale_factor"):
            out[name] = np.float32(0.2) * u
        elif leaf in ("pos_embed", "cls_token", "reg_token", "latent"):
            out[name] = np.float32(0.5) * u
        else:
            out[name] = np.float32(0.2) * u
    return out


def full_size_image(seed: int = 6) -> np.ndarray:
    """[1, 224, 224, 3] float32 uniform on [-1, 1) (PCG64's `random`)."""
    return np.random.default_rng(seed).random((1, 224, 224, 3), dtype=np.float32) * np.float32(2) - np.float32(1)


def digest(arrays) -> str:
    """SHA-256 over the arrays' float32 bytes, in order (the stored fingerprint of the NumPy-defined values)."""
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, np.float32).tobytes())
    return h.hexdigest()


def assert_parity(ref, got):
    """Per-token cosine >= 0.99999 and max error <= 1e-4 of the reference's max (the encoder port's bound)."""
    ref, got = np.asarray(ref), np.asarray(got)
    assert ref.shape == got.shape, (ref.shape, got.shape)
    cos = (ref * got).sum(-1) / (np.linalg.norm(ref, axis=-1) * np.linalg.norm(got, axis=-1))
    assert cos.min() >= 0.99999
    assert np.abs(ref - got).max() / np.abs(ref).max() <= 1e-4
