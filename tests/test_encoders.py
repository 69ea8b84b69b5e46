"""Flax encoder vs timm and transformers: parity per naming scheme, loaders, errors; no torch, timm or transformers.

The references are stored in tests/data/encoder_references.npz (`tests/_encoder_refs.py` reads it): the state
dicts of tiny random-init timm / transformers models (LayerScale, tokens and position embeddings randomised,
weights rounded to bfloat16), their input, their features at each block compared, and timm's parameter counts of
the full-size models. `tests/make_encoder_references.py` writes the file (it needs the `parity` extra:
torch, timm, transformers); `pytest -m parity tests/test_encoder_references.py` rebuilds it in memory and checks it
equals the stored one.
"""

from __future__ import annotations

import dataclasses
import json
import sys

import jax
import jax.numpy as jnp
import ml_dtypes
import numpy as np
import pytest
from _encoder_refs import (
    FULL_DEPTH,
    FULL_TOKENS,
    References,
    assert_parity,
    digest,
    full_size_image,
    full_size_state,
)

from irr_jax.encoders import CheckpointError, create, params_hash
from irr_jax.encoders.encoder import Encoder


@pytest.fixture(autouse=True, scope="module")
def highest_precision():
    with jax.default_matmul_precision("highest"):
        yield


@pytest.fixture(scope="module")
def refs():
    return References()


@pytest.fixture
def no_torch(monkeypatch):
    """`import torch` (and timm, transformers) fails inside the test, whether or not they are installed."""
    for name in ("torch", "timm", "transformers"):
        monkeypatch.setitem(sys.modules, name, None)


@pytest.mark.parametrize("kind, preset", [("dino", "tiny_dinov2"), ("siglip", "tiny_siglip")])
def test_tiny_parity_timm_naming_every_block(refs, kind, preset):
    enc = create(preset)
    params = enc.load(refs.state(f"timm_{kind}"), naming="timm")
    x = refs["x"]
    (tap,) = enc.taps
    assert tap == {"dino": 2, "siglip": 3}[kind]  # depth - 2 of 4 and 5 blocks
    for block in (0, tap, 3):
        assert_parity(refs[f"ref/timm_{kind}/block{block}"],
                      np.asarray(enc.features(params, jnp.asarray(x), block=block)))


def _openvla_dir(tmp_path, refs):
    """A checkpoint directory in the OpenVLA layout: bf16 shards + index, LayerScale renamed scale_factor."""
    from safetensors.numpy import save_file

    tensors = {}
    for prefix, model in (("vision_backbone.featurizer.", "timm_dino"),
                          ("vision_backbone.fused_featurizer.", "timm_siglip")):
        for k, v in refs.bf16_state(model).items():
            tensors[prefix + k.replace(".gamma", ".scale_factor")] = np.ascontiguousarray(v)
    tensors["language_model.model.embed_tokens.weight"] = np.zeros((4, 8), ml_dtypes.bfloat16)
    tensors["vision_backbone.projector.fc1.weight"] = np.zeros((8, 8), ml_dtypes.bfloat16)
    names = sorted(tensors)
    shards = {"model-00001-of-00002.safetensors": names[::2], "model-00002-of-00002.safetensors": names[1::2]}
    weight_map = {}
    for f, ks in shards.items():
        save_file({k: tensors[k] for k in ks}, str(tmp_path / f))
        weight_map.update({k: f for k in ks})
    (tmp_path / "model.safetensors.index.json").write_text(json.dumps({"metadata": {}, "weight_map": weight_map}))
    raw = (tmp_path / f).read_bytes()
    header = json.loads(raw[8:8 + int.from_bytes(raw[:8], "little")])
    assert {v["dtype"] for k, v in header.items() if k != "__metadata__"} == {"BF16"}  # what OpenVLA ships
    return tmp_path


def test_fused_openvla_directory_bf16(tmp_path, refs, no_torch):
    """The bf16 shards are read with NumPy and ml_dtypes alone (`no_torch`); the stored weights are bf16-exact, so
    the references are those of the same weights."""
    path = _openvla_dir(tmp_path, refs)
    enc = create("tiny_dinosiglip")
    params = enc.load(str(path), naming="openvla")
    x = refs["x"]
    feats = np.asarray(enc.features(params, jnp.asarray(np.concatenate([x, x], -1))))
    # each backbone's own second-to-last block: DINOv2 block 2 of 4, SigLIP block 3 of 5 (OpenVLA's featurizer)
    assert enc.taps == (2, 3)
    assert feats.shape == (2, 16, 32 + 48)
    assert_parity(refs["ref/timm_dino/block2"], feats[..., :32])
    assert_parity(refs["ref/timm_siglip/block3"], feats[..., 32:])
    enc.save(params, tmp_path / "native.safetensors")  # native reload
    again = enc.load(str(tmp_path / "native.safetensors"), naming="native")
    assert params_hash(again) == params_hash(params)


def test_safetensors_read_without_torch(tmp_path, no_torch):
    """The loader's own safetensors reader: bf16, f16, f32 and f64 tensors to float32 exactly; a dtype it does not
    read, a truncated file and a file that is no safetensors are errors naming the file."""
    from safetensors.numpy import save_file

    from irr_jax.encoders.loading import _Source

    rng = np.random.default_rng(0)
    want = {"a.bf16": rng.normal(size=(3, 5)).astype(ml_dtypes.bfloat16), "b.f16": rng.normal(size=7).astype(
        np.float16), "c.f32": rng.normal(size=(2, 2, 2)).astype(np.float32), "d.f64": rng.normal(size=4)}
    save_file(want, str(tmp_path / "w.safetensors"), metadata={"format": "pt"})
    src = _Source(str(tmp_path / "w.safetensors"))
    assert src.keys() == set(want)
    for k, v in want.items():
        got = src.get(k)
        assert got.dtype == np.float32 and got.shape == v.shape
        np.testing.assert_array_equal(got, v.astype(np.float32))
    save_file({"i": np.arange(3, dtype=np.int8)}, str(tmp_path / "int.safetensors"))
    with pytest.raises(CheckpointError, match=r"int\.safetensors: tensor i is I8"):
        _Source(str(tmp_path / "int.safetensors")).get("i")
    (tmp_path / "cut.safetensors").write_bytes((tmp_path / "w.safetensors").read_bytes()[:-8])
    with pytest.raises(CheckpointError, match=r"cut\.safetensors: tensor .* past the end"):
        src = _Source(str(tmp_path / "cut.safetensors"))
        for k in sorted(src.keys()):
            src.get(k)
    (tmp_path / "junk.safetensors").write_bytes(b"\x10" + b"\x00" * 7 + b"not a json header")
    with pytest.raises(CheckpointError, match=r"junk\.safetensors: not a safetensors file"):
        _Source(str(tmp_path / "junk.safetensors"))


def test_torch_state_dict_without_torch_is_a_clear_error(tmp_path, no_torch):
    path = tmp_path / "dino.pt"
    path.write_bytes(b"not read")
    with pytest.raises(CheckpointError, match=r"dino\.pt: a torch state dict; reading it needs torch "
                                              r"\(pip install torch\)"):
        create("tiny_dinov2").load(str(path), naming="timm")


def test_fused_halves_equal_each_branch_alone():
    """The fused features are each branch run alone at its own tap, concatenated: the full preset's branches
    (24 and 27 blocks) tap blocks 22 and 25, and the tiny preset's (4 and 5) blocks 2 and 3."""
    assert create("dinosiglip_224").taps == (22, 25)
    fused, dino, siglip = create("tiny_dinosiglip"), create("tiny_dinov2"), create("tiny_siglip")
    params = fused.init(jax.random.PRNGKey(7))
    x = jnp.asarray(np.random.default_rng(8).normal(size=(2, 56, 56, 3)), jnp.float32)
    run = lambda enc, p, px, block=None: np.asarray(jax.jit(enc.features, static_argnames="block")(p, px, block=block))
    feats = run(fused, params, jnp.concatenate([x, x], -1))
    np.testing.assert_allclose(feats[..., :32], run(dino, {"dino": params["dino"]}, x), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(feats[..., 32:], run(siglip, {"siglip": params["siglip"]}, x), rtol=1e-5, atol=1e-5)
    # an explicit block: one index for every branch, or one per branch; out of range is a clear error
    both = run(fused, params, jnp.concatenate([x, x], -1), block=(1, 4))
    np.testing.assert_allclose(both[..., 32:], run(siglip, {"siglip": params["siglip"]}, x, block=4), rtol=1e-5,
                               atol=1e-5)
    with pytest.raises(ValueError, match="out of range"):
        fused.features(params, jnp.concatenate([x, x], -1), block=4)  # DINOv2 has blocks 0..3


def test_bad_checkpoints_list_every_problem(refs):
    enc = create("tiny_dinov2")
    state = refs.state("timm_dino")
    broken = dict(state)
    del broken["blocks.0.attn.qkv.weight"]
    broken["blocks.1.mlp.fc1.weight"] = np.zeros((3, 3), np.float32)
    broken["blocks.9.extra"] = np.zeros(1, np.float32)
    with pytest.raises(CheckpointError) as e:
        enc.load(broken, naming="timm")
    msg = str(e.value)
    assert "missing: blocks.0.attn.qkv.weight" in msg and "blocks.1.mlp.fc1.weight" in msg
    assert "unexpected: blocks.9.extra" in msg
    with pytest.raises(CheckpointError, match="missing"):  # the wrong model: SigLIP weights into DINOv2
        enc.load(refs.state("timm_siglip"), naming="timm")
    with pytest.raises(ValueError, match="naming"):
        enc.load(state, naming="pytorch")


def test_position_embedding_resampled(refs):
    """timm's DINOv2 built at 84 px (its position embedding stored; the rest is timm_dino's, the same shapes)."""
    state = {**refs.state("timm_dino"), **refs.state("timm_dino_84")}
    assert state["pos_embed"].shape == (1, 36, 32)
    params = create("tiny_dinov2").load(state, naming="timm")  # 6x6 grid -> 4x4
    assert params["dino"]["pos_embed"].shape == (1, 16, 32)


def test_preprocess_and_pooling():
    enc = create("tiny_dinosiglip")
    img = (np.random.default_rng(3).random((2, 112, 100, 3)) * 255).astype(np.uint8)
    px = np.asarray(enc.preprocess(img))
    assert px.shape == (2, 56, 56, 6)
    # DINOv2 channels first, SigLIP second: the same image under two normalizations
    lin = px[..., 3:] * 0.5 + 0.5
    np.testing.assert_allclose(px[..., :3] * np.array([0.229, 0.224, 0.225]) + np.array([0.485, 0.456, 0.406]),
                               lin, atol=1e-5)
    params = enc.init(jax.random.PRNGKey(0))
    for pooling, dim in (("mean", 80), ("grid2x2", 320), ("grid2x2+4x4", 80 * 20)):
        z = np.asarray(enc.embed(params, jnp.asarray(px), pooling))
        assert z.shape == (2, dim)
        np.testing.assert_allclose(np.linalg.norm(z, axis=-1), 1.0, atol=1e-5)
        # eq. 1 from features a consumer already computed (the visual base's own pass): the same z
        feats = enc.features(params, jnp.asarray(px))
        np.testing.assert_allclose(np.asarray(enc.embed_features(feats, pooling)), z, atol=1e-6)
    with pytest.raises(ValueError, match="pooling of computed patch features"):
        enc.embed_features(feats, "cls")
    with pytest.raises(ValueError, match="CLS"):
        enc.embed(params, jnp.asarray(px), "cls")
    with pytest.raises(ValueError, match="pixels must be"):
        enc.features(params, jnp.zeros((1, 56, 56, 3)))


def test_resize_close_to_pil_bicubic():
    from PIL import Image

    from irr_jax.envs import make
    from irr_jax.envs.render import make_renderer

    env = make("cube_to_container")
    frame = np.asarray(jax.jit(make_renderer(env.mj_model, "third_person", 300, 300))(
        jax.jit(env.reset)(jax.random.PRNGKey(0)).pipeline_state.data)["rgb"])
    enc = create("dinov2_vits14_reg4")
    ours = (np.asarray(enc.preprocess(frame[None]))[0] * np.array([0.229, 0.224, 0.225])
            + np.array([0.485, 0.456, 0.406])) * 255
    pil = np.asarray(Image.fromarray(frame).resize((224, 224), Image.BICUBIC), np.float64)
    assert np.abs(ours - pil).mean() < 2.0  # grey levels out of 255 (measured 0.17: see README)


def test_bf16_features_bounded(refs):
    enc = create("tiny_dinov2")
    params = enc.load(refs.state("timm_dino"), naming="timm")
    x = jnp.asarray(np.random.default_rng(4).normal(size=(2, 56, 56, 3)), jnp.float32)
    f32 = np.asarray(enc.features(params, x))
    bf = create("tiny_dinov2", dtype=jnp.bfloat16)
    f16 = np.asarray(bf.features(jax.tree.map(lambda p: p.astype(jnp.bfloat16), params), x))
    assert np.linalg.norm(f16 - f32) / np.linalg.norm(f32) < 3e-2


@pytest.mark.parametrize("model, preset", [("hf_dino", "tiny_dinov2"), ("hf_siglip", "tiny_siglip")])
def test_hf_transformers_naming(refs, model, preset):
    """transformers' Dinov2WithRegistersModel / SiglipVisionModel names (q, k, v apart; DINOv2's position embedding
    over [CLS, patches]); the reference is hidden_states[tap + 1] without the prefix tokens."""
    enc = create(preset)
    params = enc.load(refs.state(model), naming="hf")
    assert_parity(refs[f"ref/{model}"], np.asarray(enc.features(params, jnp.asarray(refs["x"]))))


@pytest.mark.parametrize("timm_name, preset", [("vit_large_patch14_reg4_dinov2", "dinov2_vitl14_reg4"),
                                               ("vit_so400m_patch14_siglip_224", "siglip_so400m14_224")])
def test_full_size_parity(refs, timm_name, preset):
    """The full-size presets: every parameter of timm's full model is in the port (timm's count, stored, is exact:
    linear in depth, two shallow models give it), and the features agree at full width, heads, patch size, tokens
    and resolution with the depth cut to 4 blocks (depth only repeats the block): timm's output at a few tokens
    is stored for weights that NumPy defines (`_encoder_refs.full_size_state`)."""
    enc = create(preset)
    (name, cfg, mean, std), = enc.branches
    full = refs.meta["full_size"][timm_name]
    assert cfg.depth == full["depth"]
    port_full = sum(int(np.prod(v.shape)) for v in jax.tree.leaves(jax.eval_shape(enc.init, jax.random.PRNGKey(0))))
    assert port_full == full["params"]
    layout = [(k, tuple(s)) for k, s in full["layout"]]
    state, x = full_size_state(layout, full["seed"]), full_size_image()
    assert digest([x, *(state[k] for k, _ in layout)]) == full["digest"], \
        "NumPy's generator gave other values than when the references were written: rerun make_encoder_references.py"
    short = Encoder(preset, ((name, dataclasses.replace(cfg, depth=FULL_DEPTH), mean, std),))
    params = short.load(state, naming="timm")
    del state
    got = np.asarray(jax.jit(short.features)(params, jnp.asarray(x)))
    assert got.shape == (1, 256, enc.dim) and short.taps == (FULL_DEPTH - 2,)
    assert_parity(refs[f"ref/full/{timm_name}"], got[:, FULL_TOKENS])
