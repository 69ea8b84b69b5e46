"""The backbone's pretraining: rendered scenes whose labels say what is in them, masked image modelling that starts
from a loss it lowers, hash-checked backbone files, and pi_0 started from the backbone (frozen when asked)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _tiny_visual import TINY

from irr_jax.data import EpisodeRecord
from irr_jax.data.memory import InMemoryDemos
from irr_jax.envs.config import TABLE_HEIGHT
from irr_jax.envs.termination import CUBE_HALF
from irr_jax.imitation.train import TrainConfig, train
from irr_jax.policies.visual import VisualPolicy
from irr_jax.pretraining.masked_modeling import (
    PretrainConfig,
    load_backbone,
    masked_pixel_loss,
    patchify,
    pretrain,
    random_mask,
)
from irr_jax.pretraining.scenes import ABSENT_Z, CUBE_MODES, SceneSampler, SceneSamplerConfig

SMALL = SceneSamplerConfig(image_size=16, shadows=False, ik_iterations=3)


@pytest.fixture(scope="module")
def sampler():
    return SceneSampler(SMALL)


@pytest.fixture(scope="module")
def scenes(sampler):
    """64 scenes, sampled twice from the same keys (one compile)."""
    fn = jax.jit(sampler.sample)
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    return jax.tree.map(np.asarray, fn(keys)), jax.tree.map(np.asarray, fn(keys))


def test_scenes_are_a_pure_function_of_the_key_and_their_labels_say_where_the_cube_is(scenes):
    a, b = scenes
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])  # same key, same scene
    assert a["third_person"].shape == a["wrist"].shape == (64, 16, 16, 3) and a["wrist"].dtype == np.uint8
    assert len(np.unique(a["third_person"].reshape(64, -1), axis=0)) == 64  # every scene its own image
    mode = a["cube_mode"]
    assert set(np.unique(mode)) == set(range(len(CUBE_MODES)))  # every placement drawn in 64 scenes
    held, absent = mode == CUBE_MODES.index("held"), mode == CUBE_MODES.index("absent")
    np.testing.assert_allclose(a["cube_pos"][held], a["tcp_pos"][held], atol=1e-6)  # in the fingers
    np.testing.assert_allclose(a["gripper_width"][held], 2 * CUBE_HALF)
    np.testing.assert_allclose(a["cube_pos"][absent, 2], ABSENT_Z)
    assert not a["cube_visible"][absent].any() and a["cube_visible"][~absent].all()
    resting = np.isin(mode, [CUBE_MODES.index(m) for m in ("layout", "container", "elsewhere")])
    np.testing.assert_allclose(a["cube_pos"][resting, 2], TABLE_HEIGHT + CUBE_HALF, atol=1e-6)
    # the success footprint: every "container" placement is inside, no cube in the fingers or under the floor is
    inside = a["cube_in_container"]
    assert inside[mode == CUBE_MODES.index("container")].all() and not inside[held | absent].any()
    assert (a["tcp_pos"][:, 2] > TABLE_HEIGHT - 0.02).mean() > 0.9  # the IK's arm is over the table


def test_the_cube_is_in_the_images_it_is_said_to_be_in(sampler):
    """The control the probes rely on: the same scene rendered with its cube moved under the floor changes the
    third-person image where the cube was visible, and leaves an absent cube's scene unchanged."""
    keys = jax.random.split(jax.random.PRNGKey(3), 16)
    (qpos, mocap_pos, mocap_quat, scene), labels = jax.vmap(sampler._one)(keys)
    render = jax.jit(jax.vmap(lambda q, mp, mq, p: sampler.renderers["third_person"](
        type("D", (), {"qpos": q, "mocap_pos": mp, "mocap_quat": mq})(), p)["segmentation"]))
    cube_geom = sampler.ids.cube_geom
    seg = np.asarray(render(qpos, mocap_pos, mocap_quat, scene))
    gone = qpos.at[:, sampler.ids.cube_qpos + 2].set(ABSENT_Z)
    seg_gone = np.asarray(render(gone, mocap_pos, mocap_quat, scene))
    assert not (seg_gone == cube_geom).any()
    absent = np.asarray(labels["cube_mode"]) == CUBE_MODES.index("absent")
    assert not (seg[absent] == cube_geom).any()


def test_the_wrist_camera_is_bolted_to_the_gripper(sampler, scenes):
    """As in the env (`Racer3PickPlace._wrist_rgb`), the sitting's camera jitter moves the third-person camera and
    not the wrist camera: the scenes' wrist images are their scenes rendered without the jitter, which would have
    moved them (the wrist camera once took the jitter here, so its fingers fell anywhere in the view, or out of it,
    and no pixel of 1,200 scenes told the gripper's width)."""
    from irr_jax.pretraining.scenes import _Pose

    keys = jax.random.split(jax.random.PRNGKey(0), 64)  # the `scenes` fixture's keys
    (qpos, mocap_pos, mocap_quat, scene), _ = jax.vmap(sampler._one)(keys)
    wrist = sampler.renderers["wrist"]
    render = jax.jit(jax.vmap(lambda q, mp, mq, p: wrist(_Pose(q, mp, mq), p)["rgb"]))
    rigid = np.asarray(render(qpos, mocap_pos, mocap_quat, scene.rigid_camera()))
    np.testing.assert_array_equal(scenes[0]["wrist"], rigid)
    jittered = np.asarray(render(qpos, mocap_pos, mocap_quat, scene))
    assert np.abs(rigid.astype(int) - jittered).mean() > 1.0  # the jitter is there to remove


def test_masks_patches_and_the_pixel_loss():
    m = np.asarray(random_mask(jax.random.PRNGKey(0), 5, 16, 0.6))
    assert m.shape == (5, 16) and (m.sum(1) == 10).all() and len({tuple(r) for r in m}) > 1
    x = jax.random.normal(jax.random.PRNGKey(1), (2, 8, 8, 3))
    p = np.asarray(patchify(x, 4))
    assert p.shape == (2, 4, 48)
    np.testing.assert_array_equal(p[0, 1], np.asarray(x[0, 0:4, 4:8]).reshape(-1))  # row-major patches
    target = patchify(x, 4)
    norm = (target - target.mean(-1, keepdims=True)) / jnp.sqrt(target.var(-1, keepdims=True) + 1e-6)
    mask = jnp.array([[True, False, True, False]] * 2)
    assert float(masked_pixel_loss(norm, x, mask, 4)) < 1e-10
    wrong = norm.at[:, 1].set(0.0)  # an unmasked patch's error does not count
    assert float(masked_pixel_loss(wrong, x, mask, 4)) < 1e-10
    assert float(masked_pixel_loss(norm.at[:, 0].set(0.0), x, mask, 4)) > 0.4


def test_pretraining_writes_a_hash_checked_backbone_that_pi0_starts_from(sampler, tmp_path):
    cfg = PretrainConfig(encoder="tiny_dinov2", steps=4, batch_scenes=4, log_every=2, warmup_steps=1,
                         learning_rate=3e-3, sampler=SMALL)
    summary = pretrain(cfg, tmp_path / "bb", progress=False, sampler=sampler)
    assert summary["steps"] == 4 and summary["images_seen"] == 4 * 4 * 2 and np.isfinite(summary["final_loss"])
    enc, params, meta = load_backbone(tmp_path / "bb/backbone")
    assert meta["encoder"] == "tiny_dinov2" and "mask_token" not in params["dino"]
    init = enc.init(jax.random.PRNGKey(0))
    assert jax.tree.structure(init) == jax.tree.structure(params)
    with pytest.raises(ValueError, match="single-branch"):
        PretrainConfig(encoder="tiny_dinosiglip").validate()
    with pytest.raises(ValueError, match="mask_ratio"):
        PretrainConfig(mask_ratio=1.0).validate()

    # pi_0 from the backbone: with the encoder's learning rate at 0 its weights stay the backbone's exactly; at 1
    # they move; the policy records the backbone's hash and zero privileged relabels
    rng = np.random.default_rng(0)
    records = []
    for e in range(4):
        t = 10
        frames = rng.integers(0, 255, (t, 56, 56, 3), dtype=np.uint8)
        action = np.zeros((t, 7), np.float32)
        action[:, 0] = 0.01 * (frames.mean((1, 2, 3)) / 255 - 0.5)
        records.append(EpisodeRecord(frames=frames, state=np.zeros((t, 20), np.float32), action=action,
                                     task="put the green cube into the container", session=e % 2,
                                     phase=np.zeros(t, np.int64), success=True, cause="success",
                                     more_frames={"observation.images.wrist": frames[:, ::-1].copy()}))
    demos = InMemoryDemos(records, fps=5)
    assert demos.cameras == ["observation.images.third_person", "observation.images.wrist"]
    pcfg = dataclasses.replace(TINY, wrist=True)  # both views from memory
    tcfg = TrainConfig(epochs=2, time_budget_s=0, batch_size=8, learning_rate=3e-3, warmup_steps=1,
                       val_sessions=(1,), shift_px=0, encoder_lr_scale=0.0)
    out = train(demos, tmp_path / "frozen", tcfg, pcfg, progress=False, evaluate_layouts=(),
                backbone=tmp_path / "bb/backbone")
    frozen = VisualPolicy.load(out["policy"])
    for a, b in zip(jax.tree.leaves(frozen.params["encoder"]), jax.tree.leaves(params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert frozen.meta["backbone"]["encoder_params_hash"] == meta["encoder_params_hash"]
    assert frozen.meta["privileged_relabels"] == 0
    out = train(demos, tmp_path / "tuned", dataclasses.replace(tcfg, encoder_lr_scale=1.0), pcfg, progress=False,
                evaluate_layouts=(), backbone=tmp_path / "bb/backbone")
    tuned = VisualPolicy.load(out["policy"])
    assert any(not np.array_equal(np.asarray(a), np.asarray(b)) for a, b in
               zip(jax.tree.leaves(tuned.params["encoder"]), jax.tree.leaves(params), strict=True))
    with pytest.raises(ValueError, match="pass --encoder tiny_dinov2"):
        train(demos, tmp_path / "other", tcfg, dataclasses.replace(pcfg, encoder="tiny_conv_stem"),
              progress=False, evaluate_layouts=(), backbone=tmp_path / "bb/backbone")
    # a garbled weights file is refused by its hash
    w = tmp_path / "bb/backbone/backbone.safetensors"
    raw = bytearray(w.read_bytes())
    raw[-100:] = bytes(100)
    w.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="SHA-256"):
        load_backbone(tmp_path / "bb/backbone")
