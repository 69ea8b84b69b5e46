"""Loading foreign checkpoints into the Flax encoder: OpenVLA HF directories, timm and HF transformers names.

`load_params(encoder, source, naming)`:
  source: a directory with `model.safetensors.index.json` + shards (OpenVLA / OpenVLA-OFT), one `.safetensors`
          file, a torch `.pt`/`.bin` state dict, or a mapping name -> array.
  naming: "openvla" (`vision_backbone.featurizer.*` = DINOv2, `vision_backbone.fused_featurizer.*` = SigLIP,
          LayerScale `scale_factor`), "timm" (`gamma`; a DINOv2 position grid of another size is resampled
          bicubically to the model's grid), "hf" (transformers `Dinov2Model` / `SiglipVisionModel`).
Only the tensors the encoder needs are read (a safetensors file's header first, then each tensor's bytes); bf16,
f16 and f64 become float32, through NumPy and ml_dtypes alone (torch is needed only for `.pt`/`.bin` files).
Missing keys, unexpected keys (within the branch's prefix) and shape mismatches are reported together in one error.
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Callable, Mapping

import jax
import ml_dtypes
import numpy as np

OPENVLA_PREFIX = {"dino": "vision_backbone.featurizer.", "siglip": "vision_backbone.fused_featurizer."}


class CheckpointError(ValueError):
    pass


# safetensors dtype -> NumPy dtype (little-endian, as the format stores them); weights of other dtypes are refused
_SAFETENSORS_DTYPES = {"F32": np.dtype("<f4"), "F16": np.dtype("<f2"), "F64": np.dtype("<f8"),
                       "BF16": np.dtype(ml_dtypes.bfloat16)}


class _SafetensorsFile:
    """One .safetensors file read without a framework: the JSON header (8-byte little-endian length, then the
    table name -> dtype, shape, byte offsets) once, then a tensor's bytes on request, viewed as its dtype."""

    def __init__(self, path: pathlib.Path):
        self.path = path
        with open(path, "rb") as f:
            n = int.from_bytes(f.read(8), "little")
            size = path.stat().st_size
            if n <= 0 or 8 + n > size:
                raise CheckpointError(f"{path}: not a safetensors file (header length {n} of a {size}-byte file)")
            try:
                header = json.loads(f.read(n))
            except ValueError as e:
                raise CheckpointError(f"{path}: not a safetensors file (header is not JSON: {e})") from None
        header.pop("__metadata__", None)
        self.tensors: dict[str, dict] = header
        self._data_start = 8 + n

    def get(self, key: str) -> np.ndarray:
        info = self.tensors[key]
        dtype = _SAFETENSORS_DTYPES.get(info["dtype"])
        if dtype is None:
            raise CheckpointError(f"{self.path}: tensor {key} is {info['dtype']}; the encoder reads "
                                  f"{', '.join(_SAFETENSORS_DTYPES)} weights")
        start, end = info["data_offsets"]
        shape = tuple(info["shape"])
        if end - start != dtype.itemsize * int(np.prod(shape)):
            raise CheckpointError(f"{self.path}: tensor {key}: {end - start} bytes for {info['dtype']} {shape}")
        with open(self.path, "rb") as f:
            f.seek(self._data_start + start)
            raw = f.read(end - start)
        if len(raw) != end - start:
            raise CheckpointError(f"{self.path}: tensor {key} runs past the end of the file (truncated?)")
        return np.frombuffer(raw, dtype).reshape(shape).astype(np.float32)


class _Source:
    """Lazy name -> float32 array access over the supported checkpoint forms."""

    def __init__(self, source):
        self._mapping: Mapping | None = None
        self._files: dict[str, _SafetensorsFile] = {}
        if isinstance(source, Mapping):
            self._mapping = source
            return
        path = pathlib.Path(source)
        if path.is_dir():
            index = path / "model.safetensors.index.json"
            if index.exists():
                wm = json.loads(index.read_text())["weight_map"]
                shards = {name: _SafetensorsFile(path / name) for name in sorted(set(wm.values()))}
                self._files = {k: shards[v] for k, v in wm.items()}
            else:
                for f in sorted(path.glob("*.safetensors")):
                    self._add_file(f)
            if not self._files:
                raise CheckpointError(f"{path}: no model.safetensors.index.json and no .safetensors files")
        elif path.suffix == ".safetensors":
            self._add_file(path)
        elif path.suffix in (".pt", ".pth", ".bin"):
            try:
                import torch
            except ImportError:
                raise CheckpointError(f"{path}: a torch state dict; reading it needs torch (pip install torch), "
                                      "or save it as .safetensors, which needs none") from None

            sd = torch.load(str(path), map_location="cpu", weights_only=True)
            self._mapping = {k: v.float().numpy() for k, v in sd.items()}
        else:
            raise CheckpointError(f"{path}: not a checkpoint directory, .safetensors or torch state dict")

    def _add_file(self, f: pathlib.Path):
        st = _SafetensorsFile(f)
        for k in st.tensors:
            self._files[k] = st

    def keys(self) -> set[str]:
        return set(self._mapping) if self._mapping is not None else set(self._files)

    def get(self, key: str) -> np.ndarray:
        if self._mapping is not None:
            v = self._mapping[key]
            return np.asarray(v.float().numpy() if hasattr(v, "float") else v, np.float32)
        return self._files[key].get(key)


def _resample_pos(pos: np.ndarray, grid: int) -> np.ndarray:
    n = pos.shape[1]
    g = int(round(n**0.5))
    if g * g != n:
        raise CheckpointError(f"position embedding with {n} tokens is not a square grid")
    if g == grid:
        return pos
    x = pos.reshape(1, g, g, -1)
    y = jax.image.resize(x, (1, grid, grid, x.shape[-1]), "bicubic", antialias=True)
    return np.asarray(y).reshape(1, grid * grid, -1)


def _timm_table(cfg, prefix: str, ls_name: str) -> dict[str, tuple[str, Callable]]:
    """flax path -> (checkpoint key, transform) for one timm-layout branch."""
    lin = lambda w: w.T
    same = lambda w: w
    t: dict[str, tuple[str, Callable]] = {
        "patch_embed/kernel": (prefix + "patch_embed.proj.weight", lambda w: w.transpose(2, 3, 1, 0)),
        "patch_embed/bias": (prefix + "patch_embed.proj.bias", same),
        "pos_embed": (prefix + "pos_embed", lambda w: _resample_pos(w, cfg.grid)),
        "norm/scale": (prefix + "norm.weight", same), "norm/bias": (prefix + "norm.bias", same),
    }
    if cfg.num_cls:
        t["cls_token"] = (prefix + "cls_token", same)
    if cfg.num_registers:
        t["reg_token"] = (prefix + "reg_token", same)
    for i in range(cfg.depth):
        b, k = f"blocks_{i}/", f"{prefix}blocks.{i}."
        _norms(t, b, k, (("norm1", "norm1"), ("norm2", "norm2")))
        _mlp(t, b, k)
        for ours, theirs in (("attn/qkv", "attn.qkv"), ("attn/proj", "attn.proj")):
            t[b + ours + "/kernel"] = (k + theirs + ".weight", lin)
            t[b + ours + "/bias"] = (k + theirs + ".bias", same)
        if cfg.layerscale:
            t[b + "ls1"] = (k + f"ls1.{ls_name}", same)
            t[b + "ls2"] = (k + f"ls2.{ls_name}", same)
    if cfg.map_head:
        a = prefix + "attn_pool."
        t["attn_pool/probe"] = (a + "latent", same)
        for name in ("q", "kv", "proj"):
            t[f"attn_pool/{name}/kernel"] = (a + name + ".weight", lin)
            t[f"attn_pool/{name}/bias"] = (a + name + ".bias", same)
        _norms(t, "attn_pool/", a, (("norm", "norm"),))
        _mlp(t, "attn_pool/", a)
    return t


def _norms(t: dict, ours: str, theirs: str, pairs) -> None:
    for a, b in pairs:
        t[f"{ours}{a}/scale"] = (f"{theirs}{b}.weight", lambda w: w)
        t[f"{ours}{a}/bias"] = (f"{theirs}{b}.bias", lambda w: w)


def _mlp(t: dict, ours: str, theirs: str) -> None:
    for fc in ("fc1", "fc2"):
        t[f"{ours}mlp/{fc}/kernel"] = (f"{theirs}mlp.{fc}.weight", lambda w: w.T)
        t[f"{ours}mlp/{fc}/bias"] = (f"{theirs}mlp.{fc}.bias", lambda w: w)


def _hf_table(cfg, src: _Source) -> dict[str, tuple[str | tuple[str, ...], Callable]]:
    """transformers Dinov2(WithRegisters)Model / SiglipVisionModel names (q, k, v stored separately)."""
    lin = lambda w: w.T
    same = lambda w: w
    qkv_w = lambda q, k, v: np.concatenate([q, k, v], 0).T
    qkv_b = lambda q, k, v: np.concatenate([q, k, v], 0)
    t: dict = {}
    if cfg.num_cls:  # DINOv2: position embedding covers [cls, patches]; fold the cls part into the token
        e = "embeddings."
        t["patch_embed/kernel"] = (e + "patch_embeddings.projection.weight", lambda w: w.transpose(2, 3, 1, 0))
        t["patch_embed/bias"] = (e + "patch_embeddings.projection.bias", same)
        t["pos_embed"] = (e + "position_embeddings", lambda w: _resample_pos(w[:, 1:], cfg.grid))
        t["cls_token"] = ((e + "cls_token", e + "position_embeddings"), lambda c, p: c + p[:, :1])
        if cfg.num_registers:
            t["reg_token"] = (e + "register_tokens", same)
        t["norm/scale"], t["norm/bias"] = ("layernorm.weight", same), ("layernorm.bias", same)
        # transformers 4.x: attention.attention.{query,key,value} + attention.output.dense; 5.x: attention.*_proj
        new_names = "encoder.layer.0.attention.q_proj.weight" in src.keys()
        qkv_names = ("q_proj", "k_proj", "v_proj") if new_names else ("attention.query", "attention.key",
                                                                       "attention.value")
        out_name = "o_proj" if new_names else "output.dense"
        for i in range(cfg.depth):
            b, k = f"blocks_{i}/", f"encoder.layer.{i}."
            att = k + "attention."
            t[b + "attn/qkv/kernel"] = (tuple(att + n + ".weight" for n in qkv_names), qkv_w)
            t[b + "attn/qkv/bias"] = (tuple(att + n + ".bias" for n in qkv_names), qkv_b)
            t[b + "attn/proj/kernel"] = (att + out_name + ".weight", lin)
            t[b + "attn/proj/bias"] = (att + out_name + ".bias", same)
            _norms(t, b, k, (("norm1", "norm1"), ("norm2", "norm2")))
            _mlp(t, b, k)
            t[b + "ls1"], t[b + "ls2"] = (k + "layer_scale1.lambda1", same), (k + "layer_scale2.lambda1", same)
        return t
    v = "vision_model." if any(key.startswith("vision_model.") for key in src.keys()) else ""
    e = v + "embeddings."
    t["patch_embed/kernel"] = (e + "patch_embedding.weight", lambda w: w.transpose(2, 3, 1, 0))
    t["patch_embed/bias"] = (e + "patch_embedding.bias", same)
    t["pos_embed"] = (e + "position_embedding.weight", lambda w: _resample_pos(w[None], cfg.grid))
    t["norm/scale"], t["norm/bias"] = (v + "post_layernorm.weight", same), (v + "post_layernorm.bias", same)
    for i in range(cfg.depth):
        b, k = f"blocks_{i}/", f"{v}encoder.layers.{i}."
        att = k + "self_attn."
        t[b + "attn/qkv/kernel"] = (tuple(att + n + "_proj.weight" for n in "qkv"), qkv_w)
        t[b + "attn/qkv/bias"] = (tuple(att + n + "_proj.bias" for n in "qkv"), qkv_b)
        t[b + "attn/proj/kernel"] = (att + "out_proj.weight", lin)
        t[b + "attn/proj/bias"] = (att + "out_proj.bias", same)
        _norms(t, b, k, (("norm1", "layer_norm1"), ("norm2", "layer_norm2")))
        _mlp(t, b, k)
    if cfg.map_head:
        h = v + "head."
        t["attn_pool/probe"] = (h + "probe", same)
        d = cfg.width
        t["attn_pool/q/kernel"] = (h + "attention.in_proj_weight", lambda w: w[:d].T)
        t["attn_pool/q/bias"] = (h + "attention.in_proj_bias", lambda w: w[:d])
        t["attn_pool/kv/kernel"] = (h + "attention.in_proj_weight", lambda w: w[d:].T)
        t["attn_pool/kv/bias"] = (h + "attention.in_proj_bias", lambda w: w[d:])
        t["attn_pool/proj/kernel"] = (h + "attention.out_proj.weight", lin)
        t["attn_pool/proj/bias"] = (h + "attention.out_proj.bias", same)
        _norms(t, "attn_pool/", h, (("norm", "layernorm"),))
        _mlp(t, "attn_pool/", h)
    return t


def _load_native(encoder, src: _Source) -> dict:
    expected = jax.eval_shape(encoder.init, jax.random.PRNGKey(0))
    want = {"/".join(str(getattr(k, "key", k)) for k in p): tuple(v.shape)
            for p, v in jax.tree_util.tree_flatten_with_path(expected)[0]}
    have = src.keys()
    missing, unexpected = sorted(set(want) - have), sorted(have - set(want))
    flat = {k: src.get(k) for k in want if k in have}
    bad = [f"{k}: {v.shape} vs {want[k]}" for k, v in flat.items() if tuple(v.shape) != want[k]]
    if missing or unexpected or bad:
        raise CheckpointError(f"native checkpoint does not fit {encoder.name!r}: missing {missing} | "
                              f"unexpected {unexpected} | shape mismatch {bad}")
    return _nest(flat)


def _nest(flat: dict[str, np.ndarray]) -> dict:
    out: dict = {}
    for path, v in flat.items():
        node = out
        parts = path.split("/")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = v
    return out


def save_native(params: dict, path: str | pathlib.Path) -> None:
    """Write loaded params as one safetensors file with "/"-joined Flax paths (fast reloads: naming="native")."""
    from safetensors.numpy import save_file

    flat = {"/".join(str(getattr(k, "key", k)) for k in p): np.ascontiguousarray(np.asarray(v, np.float32))
            for p, v in jax.tree_util.tree_flatten_with_path(params)[0]}
    save_file(flat, str(path))


def read_weights_meta(directory, meta_name: str, weights_name: str, fmt: str, what: str) -> dict:
    """The JSON beside a `save_native` weights file, checked: both files present (else FileNotFoundError naming
    `what`, e.g. "a visual policy directory"), its "format" is `fmt`, and its "weights_sha256" is the file's."""
    import hashlib
    import json

    d = pathlib.Path(directory)
    for name in (meta_name, weights_name):
        if not (d / name).exists():
            raise FileNotFoundError(f"{d / name} missing ({what} holds {meta_name} and {weights_name})")
    meta = json.loads((d / meta_name).read_text())
    if meta.get("format") != fmt:
        raise ValueError(f"{d / meta_name}: format {meta.get('format')!r}, expected {fmt!r}")
    digest = hashlib.sha256((d / weights_name).read_bytes()).hexdigest()
    if digest != meta["weights_sha256"]:
        raise ValueError(f"{d / weights_name}: SHA-256 {digest[:12]}... differs from {meta_name}'s "
                         f"{meta['weights_sha256'][:12]}... (edited or truncated)")
    return meta


def load_native_like(path: str | pathlib.Path, like) -> dict:
    """Params of the tree structure and shapes of `like` (e.g. `jax.eval_shape` of an init) from a `save_native`
    file; a tensor missing or of another shape is a ValueError naming it."""
    from safetensors.numpy import load_file

    flat = load_file(str(path))
    leaves = []
    for p, shape in jax.tree_util.tree_flatten_with_path(like)[0]:
        key = "/".join(str(getattr(k, "key", k)) for k in p)
        if key not in flat or flat[key].shape != shape.shape:
            raise ValueError(f"{path}: tensor {key!r} missing or of another shape (want {shape.shape})")
        leaves.append(jax.numpy.asarray(flat[key]))
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(like), leaves)


def load_params(encoder, source, naming: str = "openvla") -> dict:
    if naming not in ("openvla", "timm", "hf", "native"):
        raise ValueError(f"naming must be 'openvla', 'timm', 'hf' or 'native', got {naming!r}")
    src = _Source(source)
    if naming == "native":
        return _load_native(encoder, src)
    keys = src.keys()
    expected = jax.tree.map(lambda x: x.shape, jax.eval_shape(encoder.init, jax.random.PRNGKey(0)))
    params, missing, mismatched, used = {}, [], [], set()
    multi = len(encoder.branches) > 1
    for name, cfg, _, _ in encoder.branches:
        if naming == "openvla":
            table = _timm_table(cfg, OPENVLA_PREFIX[name], "scale_factor")
        elif naming == "timm":
            table = _timm_table(cfg, f"{name}." if multi else "", "gamma")
        else:
            table = _hf_table(cfg, src)
        shapes = {"/".join(str(getattr(k, "key", k)) for k in p): s
                  for p, s in jax.tree_util.tree_flatten_with_path(expected[name],
                                                                   is_leaf=lambda x: isinstance(x, tuple))[0]}
        flat = {}
        for path, (key, fn) in table.items():
            ks = key if isinstance(key, tuple) else (key,)
            absent = [k for k in ks if k not in keys]
            if absent:
                missing.extend(absent)
                continue
            used.update(ks)
            value = fn(*(src.get(k) for k in ks))
            if tuple(value.shape) != tuple(shapes[path]):
                mismatched.append(f"{ks[0]}: checkpoint {tuple(value.shape)} -> {path} expects {tuple(shapes[path])}")
                continue
            flat[path] = np.ascontiguousarray(value, np.float32)
        params[name] = _nest(flat)
    scope = [OPENVLA_PREFIX[n] for n, *_ in encoder.branches] if naming == "openvla" else [""]
    ignorable = {"embeddings.mask_token"}  # HF DINOv2's masked-image-modeling token: unused at inference
    unexpected = sorted(k for k in keys - used - ignorable if any(k.startswith(s) for s in scope))
    problems = ([f"missing: {', '.join(sorted(set(missing)))}"] if missing else []) + \
               ([f"unexpected: {', '.join(unexpected)}"] if unexpected else []) + \
               ([f"shape mismatch: {'; '.join(mismatched)}"] if mismatched else [])
    if problems:
        raise CheckpointError(f"checkpoint does not fit encoder {encoder.name!r} ({naming} naming): "
                              + " | ".join(problems))
    return params
