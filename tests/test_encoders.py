"""Flax encoder vs timm (random init, LayerScale randomised): parity per naming scheme, loaders, errors."""

from __future__ import annotations

import dataclasses
import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="torch is in the test extra")  # installed by .ci/run
timm = pytest.importorskip("timm", reason="timm is in the test extra")
from timm.models.vision_transformer import VisionTransformer  # noqa: E402

from irr_jax.encoders import CheckpointError, create, params_hash  # noqa: E402
from irr_jax.encoders.encoder import Encoder  # noqa: E402

warnings.filterwarnings("ignore", category=FutureWarning)


@pytest.fixture(autouse=True, scope="module")
def highest_precision():
    with jax.default_matmul_precision("highest"):
        torch.backends.cuda.matmul.allow_tf32 = False
        yield


def _randomise(m, seed=0):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for n, p in m.named_parameters():
            if any(s in n for s in ("gamma", "token", "pos_embed", "latent")):
                p.copy_(0.2 * torch.randn(p.shape, generator=g))
    return m.eval()


def tiny_timm(kind: str, seed=0):
    torch.manual_seed(seed)
    if kind == "dino":
        m = VisionTransformer(img_size=56, patch_size=14, embed_dim=32, depth=4, num_heads=2, mlp_ratio=2,
                              init_values=1e-5, reg_tokens=4, no_embed_class=True, num_classes=0)
    else:
        m = VisionTransformer(img_size=56, patch_size=14, embed_dim=48, depth=5, num_heads=4, mlp_ratio=2,
                              class_token=False, global_pool="map", num_classes=0)
    return _randomise(m, seed)


def ref_features(m, x: np.ndarray, block: int) -> np.ndarray:
    with torch.no_grad():
        return m.get_intermediate_layers(torch.from_numpy(x).permute(0, 3, 1, 2), n=[block])[0].numpy()


def assert_parity(ref, got):
    cos = (ref * got).sum(-1) / (np.linalg.norm(ref, axis=-1) * np.linalg.norm(got, axis=-1))
    assert cos.min() >= 0.99999
    assert np.abs(ref - got).max() / np.abs(ref).max() <= 1e-4


def sd(m):
    return {k: v.detach().numpy() for k, v in m.state_dict().items()}


@pytest.mark.parametrize("kind, preset", [("dino", "tiny_dinov2"), ("siglip", "tiny_siglip")])
def test_tiny_parity_timm_naming_every_block(kind, preset):
    m, enc = tiny_timm(kind), create(preset)
    params = enc.load(sd(m), naming="timm")
    x = np.random.default_rng(1).normal(size=(2, 56, 56, 3)).astype(np.float32)
    (tap,) = enc.taps
    assert tap == {"dino": 2, "siglip": 3}[kind]  # depth - 2 of 4 and 5 blocks
    for block in (0, tap, 3):
        assert_parity(ref_features(m, x, block), np.asarray(enc.features(params, jnp.asarray(x), block=block)))


def _openvla_dir(tmp_path, dino, siglip):
    """A checkpoint directory in the OpenVLA layout: bf16 shards + index, LayerScale renamed scale_factor."""
    from safetensors.torch import save_file

    tensors = {}
    for prefix, m in (("vision_backbone.featurizer.", dino), ("vision_backbone.fused_featurizer.", siglip)):
        for k, v in m.state_dict().items():
            tensors[prefix + k.replace(".gamma", ".scale_factor")] = v.to(torch.bfloat16).contiguous()
    tensors["language_model.model.embed_tokens.weight"] = torch.zeros(4, 8, dtype=torch.bfloat16)
    tensors["vision_backbone.projector.fc1.weight"] = torch.zeros(8, 8, dtype=torch.bfloat16)
    names = sorted(tensors)
    shards = {"model-00001-of-00002.safetensors": names[::2], "model-00002-of-00002.safetensors": names[1::2]}
    weight_map = {}
    for f, ks in shards.items():
        save_file({k: tensors[k] for k in ks}, str(tmp_path / f))
        weight_map.update({k: f for k in ks})
    (tmp_path / "model.safetensors.index.json").write_text(json.dumps({"metadata": {}, "weight_map": weight_map}))
    return tmp_path


def test_fused_openvla_directory_bf16(tmp_path):
    dino, siglip = tiny_timm("dino", 0), tiny_timm("siglip", 1)
    path = _openvla_dir(tmp_path, dino, siglip)
    # the bf16 weights are the truth the loader must reproduce: round the references the same way
    for m in (dino, siglip):
        with torch.no_grad():
            for p in m.parameters():
                p.copy_(p.to(torch.bfloat16).float())
    enc = create("tiny_dinosiglip")
    params = enc.load(str(path), naming="openvla")
    x = np.random.default_rng(2).normal(size=(2, 56, 56, 3)).astype(np.float32)
    feats = np.asarray(enc.features(params, jnp.asarray(np.concatenate([x, x], -1))))
    # each backbone's own second-to-last block: DINOv2 block 2 of 4, SigLIP block 3 of 5 (OpenVLA's featurizer)
    assert enc.taps == (2, 3)
    assert feats.shape == (2, 16, 32 + 48)
    assert_parity(ref_features(dino, x, 2), feats[..., :32])
    assert_parity(ref_features(siglip, x, 3), feats[..., 32:])
    enc.save(params, tmp_path / "native.safetensors")  # native reload
    again = enc.load(str(tmp_path / "native.safetensors"), naming="native")
    assert params_hash(again) == params_hash(params)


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


def test_bad_checkpoints_list_every_problem():
    m = tiny_timm("dino")
    enc = create("tiny_dinov2")
    state = sd(m)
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
        enc.load(sd(tiny_timm("siglip")), naming="timm")
    with pytest.raises(ValueError, match="naming"):
        enc.load(state, naming="pytorch")


def test_position_embedding_resampled():
    m = VisionTransformer(img_size=84, patch_size=14, embed_dim=32, depth=4, num_heads=2, mlp_ratio=2,
                          init_values=1e-5, reg_tokens=4, no_embed_class=True, num_classes=0)
    params = create("tiny_dinov2").load(sd(_randomise(m)), naming="timm")  # 6x6 grid -> 4x4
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


def test_bf16_features_bounded():
    m, enc = tiny_timm("dino"), create("tiny_dinov2")
    params = enc.load(sd(m), naming="timm")
    x = jnp.asarray(np.random.default_rng(4).normal(size=(2, 56, 56, 3)), jnp.float32)
    f32 = np.asarray(enc.features(params, x))
    bf = create("tiny_dinov2", dtype=jnp.bfloat16)
    f16 = np.asarray(bf.features(jax.tree.map(lambda p: p.astype(jnp.bfloat16), params), x))
    assert np.linalg.norm(f16 - f32) / np.linalg.norm(f32) < 3e-2


def test_hf_transformers_naming():
    transformers = pytest.importorskip("transformers", reason="transformers is in the test extra")
    x = np.random.default_rng(5).normal(size=(2, 56, 56, 3)).astype(np.float32)
    torch.manual_seed(0)
    dcfg = transformers.Dinov2WithRegistersConfig(
        hidden_size=32, num_hidden_layers=4, num_attention_heads=2, mlp_ratio=2, image_size=56,
        patch_size=14, num_register_tokens=4, layerscale_value=0.3, hidden_act="gelu")
    scfg = transformers.SiglipVisionConfig(hidden_size=48, num_hidden_layers=5, num_attention_heads=4,
                                           intermediate_size=96, image_size=56, patch_size=14, hidden_act="gelu")
    for model, preset, prefix in ((transformers.Dinov2WithRegistersModel(dcfg), "tiny_dinov2", 5),
                                  (transformers.SiglipVisionModel(scfg), "tiny_siglip", 0)):
        model = _randomise(model).eval()
        with torch.no_grad():
            for n, p in model.named_parameters():
                if "lambda1" in n or "position" in n or "probe" in n:
                    p.copy_(0.3 * torch.randn_like(p))
        enc = create(preset)
        params = enc.load(sd(model), naming="hf")
        with torch.no_grad():
            hs = model(pixel_values=torch.from_numpy(x).permute(0, 3, 1, 2), output_hidden_states=True)
        ref = hs.hidden_states[enc.taps[0] + 1][:, prefix:].numpy()
        assert_parity(ref, np.asarray(enc.features(params, jnp.asarray(x))))


@pytest.mark.parametrize("timm_name, preset", [("vit_large_patch14_reg4_dinov2", "dinov2_vitl14_reg4"),
                                               ("vit_so400m_patch14_siglip_224", "siglip_so400m14_224")])
def test_full_size_parity(timm_name, preset):
    """The full-size presets: every parameter of timm's full model is in the port (counted exactly: timm's
    count is linear in depth, so two shallow models give it), and the features agree at full width, heads,
    patch size, tokens and resolution with the depth cut to 4 blocks (depth only repeats the block)."""
    enc = create(preset)
    (name, cfg, mean, std), = enc.branches
    counts = [sum(p.numel() for p in timm.create_model(timm_name, pretrained=False, num_classes=0, img_size=224,
                                                        depth=d).parameters()) for d in (2, 3)]
    timm_full = counts[0] + (cfg.depth - 2) * (counts[1] - counts[0])
    port_full = sum(int(np.prod(v.shape)) for v in jax.tree.leaves(jax.eval_shape(enc.init, jax.random.PRNGKey(0))))
    assert port_full == timm_full
    m = _randomise(timm.create_model(timm_name, pretrained=False, num_classes=0, img_size=224, depth=4))
    short = Encoder(preset, ((name, dataclasses.replace(cfg, depth=4), mean, std),))
    params = short.load(sd(m), naming="timm")
    x = np.random.default_rng(6).normal(size=(1, 224, 224, 3)).astype(np.float32)
    got = np.asarray(jax.jit(short.features)(params, jnp.asarray(x)))
    assert got.shape == (1, 256, enc.dim) and short.taps == (2,)
    assert_parity(ref_features(m, x, short.taps[0]), got)
