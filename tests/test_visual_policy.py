"""The visual base policy pi_0: a pure function of image, proprioception and task (never the privileged state),
files that round-trip and refuse tampering, imitation training on a small dataset, phi's embedding spec."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _tiny_visual import TINY, tiny_visual_policy

from irr_jax.data import DatasetWriter, EpisodeRecord
from irr_jax.data.memory import InMemoryDemos
from irr_jax.imitation.train import TrainConfig, chunk_targets, goal_offset_targets, train
from irr_jax.policies.visual import (
    VisualPolicy,
    VisualPolicyConfig,
    spatial_keypoints,
    tcp_reference,
)


def _policy(seed=0):
    return tiny_visual_policy(seed, action_std=0.01)


@pytest.fixture(scope="module")
def tiny():
    """A random tiny policy and one compiled forward pass with its parameters as an argument (shared)."""
    policy = _policy(3)
    return policy, jax.jit(policy.actions)


def _obs(rng):
    return {"image": jnp.asarray(rng.integers(0, 255, (56, 56, 3)), jnp.uint8),
            "proprio": jnp.asarray(rng.normal(size=20), jnp.float32), "task": jnp.zeros(4).at[0].set(1.0),
            "privileged": jnp.asarray(rng.normal(size=17), jnp.float32), "time": jnp.zeros(1)}


def test_policy_reads_no_privileged_state_and_needs_the_image(tiny):
    policy, _ = tiny
    obs = _obs(np.random.default_rng(0))
    act = jax.jit(policy.__call__)
    a = np.asarray(act(obs, jax.random.PRNGKey(0)))
    assert a.shape == (5, 7) and np.all(np.isfinite(a))
    poisoned = {**obs, "privileged": jnp.full(17, jnp.nan)}
    np.testing.assert_array_equal(np.asarray(act(poisoned, jax.random.PRNGKey(1))), a)
    # the image does matter
    assert not np.array_equal(np.asarray(act({**obs, "image": obs["image"][::-1]}, jax.random.PRNGKey(0))), a)
    with pytest.raises(ValueError, match="render=True"):
        policy({k: v for k, v in obs.items() if k != "image"}, jax.random.PRNGKey(0))
    assert policy.env_overrides == {"render": True, "render_size": 56}


def test_save_load_round_trip_spec_and_tampering(tiny, tmp_path):
    policy, actions = tiny
    obs = _obs(np.random.default_rng(1))
    d = policy.save(tmp_path / "pi0", {"note": "test"})
    again = VisualPolicy.load(d)
    batch = (obs["image"][None], obs["proprio"][None], obs["task"][None])
    np.testing.assert_allclose(np.asarray(actions(again.params, *batch)), np.asarray(actions(policy.params, *batch)),
                               atol=1e-6)
    spec = again.embedding_spec()
    assert spec == policy.embedding_spec() and spec.encoder == "tiny_dinov2" and spec.dim == 32
    meta = json.loads((d / "policy.json").read_text())
    assert meta["phi"]["spec"]["weights_hash"] == spec.weights_hash and meta["note"] == "test"
    z = np.asarray(jax.jit(again.embed)(obs["image"][None]))
    np.testing.assert_allclose(np.linalg.norm(z, axis=-1), 1.0, atol=1e-5)
    raw = (d / "policy.safetensors").read_bytes()
    (d / "policy.safetensors").write_bytes(raw[:-8] + b"\0" * 8)
    with pytest.raises(ValueError, match="SHA-256"):
        VisualPolicy.load(d)
    with pytest.raises(FileNotFoundError):
        VisualPolicy.load(tmp_path / "nothing")


def test_spatial_keypoints_find_the_peaked_patch():
    g = 4
    logits = np.full((2, g * g, 3), -50.0, np.float32)
    logits[0, 1 * g + 3, 0] = 50.0  # row 1, column 3: x = 1, y = -1/3
    logits[1, 3 * g + 0, 2] = 50.0  # row 3, column 0: x = -1, y = 1
    kp = np.asarray(spatial_keypoints(jnp.asarray(logits))).reshape(2, 3, 2)
    np.testing.assert_allclose(kp[0, 0], [1.0, -1.0 / 3], atol=1e-5)
    np.testing.assert_allclose(kp[1, 2], [-1.0, 1.0], atol=1e-5)
    np.testing.assert_allclose(kp[0, 1], [0.0, 0.0], atol=1e-5)  # flat logits: the grid's centre
    with pytest.raises(ValueError, match="square"):
        spatial_keypoints(jnp.zeros((1, 12, 2)))


def test_chunk_targets_repeat_the_last_action():
    a = np.arange(4 * 7, dtype=np.float32).reshape(4, 7)
    c = chunk_targets(a, 5)
    assert c.shape == (4, 5, 7)
    np.testing.assert_array_equal(c[1, :3], a[1:4])
    np.testing.assert_array_equal(c[2, 2:], np.repeat(a[3:4], 3, 0))


def test_goal_offsets_label_the_grasp_that_held_and_its_release():
    """A demo with a regrasp: closes at 3, opens at 5 (missed), closes at 7 (held), opens at 10 (release)."""
    t = 12
    state = np.zeros((t, 20), np.float32)
    state[:, 12] = 0.01 * np.arange(t)  # TCP x moves 1 cm per step
    state[:, 14] = 0.3
    g = -np.ones(t, np.float32)
    g[3:5] = 1.0
    g[7:10] = 1.0
    action = np.zeros((t, 7), np.float32)
    action[:, 6] = g
    off = goal_offset_targets(state, action) * 0.1  # m
    np.testing.assert_allclose(off[:, 0], 0.07 - 0.01 * np.arange(t), atol=1e-6)  # grasp at step 7
    np.testing.assert_allclose(off[:, 3], 0.10 - 0.01 * np.arange(t), atol=1e-6)  # release at step 10
    np.testing.assert_allclose(off[:, [1, 2, 4, 5, 6]], 0.0, atol=1e-6)
    # the grasp's yaw relative to the TCP's: the TCP turns about z by 0.05 rad per step (quaternion wxyz)
    yaw = 0.05 * np.arange(t)
    state[:, 15], state[:, 18] = np.cos(yaw / 2), np.sin(yaw / 2)
    np.testing.assert_allclose(goal_offset_targets(state, action)[:, 6] * 0.1, 0.35 - yaw, atol=1e-5)
    # never closed: both points are the last step
    action[:, 6] = -1.0
    np.testing.assert_allclose(goal_offset_targets(state, action)[0, [0, 3]] * 0.1, [0.11, 0.11], atol=1e-6)


def test_goal_offsets_are_read_from_the_image_and_refused_without_the_head(tiny):
    policy, _ = tiny
    obs = _obs(np.random.default_rng(4))
    points, yaw = policy.goal_offsets(obs["image"][None], obs["proprio"][None], obs["task"][None])
    assert points.shape == (1, 2, 3) and yaw.shape == (1,) and np.all(np.isfinite(np.asarray(points)))
    plain = dataclasses.replace(TINY, goal_offsets=False)
    bare = VisualPolicy(plain, VisualPolicy.init_params(plain, jax.random.PRNGKey(0)), policy.norm)
    with pytest.raises(ValueError, match="without goal offsets"):
        bare.goal_offsets(obs["image"][None], obs["proprio"][None], obs["task"][None])
    assert bare.apply_with_offsets(bare.params, obs["image"][None], obs["proprio"][None], obs["task"][None])[1] is None


def test_stem_keypoints_read_the_convolutional_stem():
    cfg = VisualPolicyConfig(encoder="tiny_conv_stem", token_dim=0, keypoints=0, stem_keypoints=4, proprio_embed=8,
                             hidden=(32,))
    policy = VisualPolicy(cfg, VisualPolicy.init_params(cfg, jax.random.PRNGKey(0)), _policy().norm)
    img = np.random.default_rng(5).integers(0, 255, (2, 56, 56, 3)).astype(np.uint8)
    stem = policy.encoder.stem_features(policy.params["encoder"], policy.encoder.preprocess(jnp.asarray(img)))
    assert stem.shape == (2, 14, 14, 16)  # two stride-2 layers: 56 -> 14
    obs = _obs(np.random.default_rng(6))
    a = np.asarray(policy.actions(policy.params, jnp.asarray(img[:1]), obs["proprio"][None], obs["task"][None]))
    b = np.asarray(policy.actions(policy.params, jnp.asarray(img[1:]), obs["proprio"][None], obs["task"][None]))
    assert a.shape == (1, 5, 7) and not np.allclose(a, b)  # the image reaches the actions through the stem alone
    with pytest.raises(ValueError, match="convolutional stem"):
        VisualPolicyConfig(encoder="tiny_dinov2", stem_keypoints=4)
    with pytest.raises(ValueError, match="not all 0"):
        VisualPolicyConfig(encoder="tiny_dinov2", token_dim=0, keypoints=0)


def test_imitation_training_fits_and_selects_by_held_out_session(tmp_path):
    """A tiny dataset whose action is a function of the image: training lowers the held-out L1, saves the best."""
    rng = np.random.default_rng(2)
    records = []
    for e in range(6):
        t = 12
        bright = rng.uniform(0.2, 0.8, t)
        frames = (np.ones((t, 56, 56, 3)) * bright[:, None, None, None] * 255).astype(np.uint8)
        action = np.zeros((t, 7), np.float32)
        action[:, 0] = 0.01 * (bright - 0.5)  # move along x in proportion to the image brightness
        records.append(EpisodeRecord(frames=frames, state=np.zeros((t, 20), np.float32), action=action,
                                     task="put the green cube into the container", session=e % 3,
                                     phase=np.zeros(t, np.int64), success=True, cause="success"))
    with DatasetWriter(tmp_path / "ds", fps=5, image_size=56) as w:
        for rec in records:
            w.add_episode(rec)
    cfg = TrainConfig(epochs=6, time_budget_s=0, batch_size=8, learning_rate=3e-3, warmup_steps=5,
                      val_sessions=(2,), shift_px=0)
    summary = train(tmp_path / "ds", tmp_path / "run", cfg, TINY, progress=False, evaluate_layouts=())
    rows = [json.loads(line) for line in (tmp_path / "run/progress.jsonl").read_text().splitlines()]
    assert len(rows) == 6 and rows[-1]["val_l1"] < 0.7 * rows[0]["val_l1"], rows
    assert all(np.isfinite(r["val_offset_l1"]) for r in rows)
    assert summary["train_episodes"] == 4 and summary["val_episodes"] == 2
    best = VisualPolicy.load(tmp_path / "run/policy")
    assert best.meta["val_l1"] == pytest.approx(min(r["val_l1"] for r in rows))
    # demonstrations held in memory load the same way (test_data checks they read as the files do); a training
    # set smaller than one batch is refused
    with pytest.raises(ValueError, match="fewer than one batch"):
        train(InMemoryDemos(records, fps=5), tmp_path / "big", dataclasses.replace(cfg, batch_size=1000), TINY,
              progress=False, evaluate_layouts=())
    with pytest.raises(ValueError, match="validation episodes"):
        train(tmp_path / "ds", tmp_path / "bad", TrainConfig(val_sessions=(9,)), TINY, progress=False,
              evaluate_layouts=())


def test_a_second_view_the_wrist_camera_is_read_trained_and_required(tmp_path):
    """VisualPolicyConfig.wrist: the wrist image changes the actions and is required; training pairs a second
    recording of the same episodes by the wrist camera and refuses one whose actions differ or a missing view."""
    cfg = dataclasses.replace(TINY, wrist=True)
    policy = VisualPolicy(cfg, VisualPolicy.init_params(cfg, jax.random.PRNGKey(0)), _policy().norm)
    rng = np.random.default_rng(4)
    obs = {**_obs(rng), "wrist_image": jnp.asarray(rng.integers(0, 255, (56, 56, 3)), jnp.uint8)}
    act = jax.jit(policy.__call__)
    a = np.asarray(act(obs, jax.random.PRNGKey(0)))
    assert not np.array_equal(np.asarray(act({**obs, "wrist_image": obs["wrist_image"][::-1]},
                                             jax.random.PRNGKey(0))), a)
    with pytest.raises(ValueError, match="wrist_image"):
        policy({k: v for k, v in obs.items() if k != "wrist_image"}, jax.random.PRNGKey(0))
    assert policy.env_overrides == {"render": True, "render_size": 56, "wrist_image": True}

    def write(root, camera, flip=1.0):
        with DatasetWriter(root, fps=5, image_size=56, camera=camera) as w:
            for e in range(4):
                t = 10
                level = np.linspace(0.2, 0.8, t) if camera.endswith("wrist") else np.full(t, 0.5)
                frames = (np.ones((t, 56, 56, 3)) * level[:, None, None, None] * 255).astype(np.uint8)
                action = np.zeros((t, 7), np.float32)
                action[:, 0] = flip * 0.01 * (np.linspace(0.2, 0.8, t) - 0.5)  # told by the wrist view alone
                w.add_episode(EpisodeRecord(frames=frames, state=np.zeros((t, 20), np.float32), action=action,
                                            task="put the green cube into the container", session=e % 2,
                                            phase=np.zeros(t, np.int64), success=True, cause="success"))
        return root

    tp = write(tmp_path / "tp", "observation.images.third_person")
    wr = write(tmp_path / "wr", "observation.images.wrist")
    tcfg = TrainConfig(epochs=2, time_budget_s=0, batch_size=8, learning_rate=3e-3, warmup_steps=2,
                       val_sessions=(1,), shift_px=0)
    with pytest.raises(ValueError, match="no 'observation.images.wrist' video feature"):
        train(tp, tmp_path / "none", tcfg, cfg, progress=False, evaluate_layouts=())
    with pytest.raises(ValueError, match="disagree on its actions"):
        train(tp, tmp_path / "bad", tcfg, cfg, progress=False, evaluate_layouts=(),
              wrist_data=write(tmp_path / "other", "observation.images.wrist", flip=-1.0))
    with pytest.raises(ValueError, match="VisualPolicyConfig.wrist is False"):
        train(tp, tmp_path / "off", tcfg, TINY, progress=False, evaluate_layouts=(), wrist_data=wr)
    # --steps: the gradient-step budget sets the epochs (2 training episodes x 10 rows / batch 8 = 2 steps each)
    summary = train(tp, tmp_path / "run", dataclasses.replace(tcfg, steps=6), cfg, progress=False,
                    evaluate_layouts=(), wrist_data=wr)
    assert (summary["epochs"], summary["steps"]) == (3, 6) and np.isfinite(summary["best_val_l1"])
    with pytest.raises(ValueError, match="steps must be >= 0"):
        TrainConfig(steps=-1).validate()
    assert VisualPolicy.load(tmp_path / "run/policy").config.wrist


def test_without_velocity_input_the_joint_velocities_do_not_reach_the_actions():
    """velocity_input=False: changing p_t's qdot (6:12) changes nothing; changing q does."""
    cfg = dataclasses.replace(TINY, velocity_input=False)
    policy = VisualPolicy(cfg, VisualPolicy.init_params(cfg, jax.random.PRNGKey(1)), _policy().norm)
    obs = _obs(np.random.default_rng(5))
    act = jax.jit(policy.__call__)
    a = np.asarray(act(obs, jax.random.PRNGKey(0)))
    moving = {**obs, "proprio": obs["proprio"].at[6:12].add(3.0)}
    np.testing.assert_array_equal(np.asarray(act(moving, jax.random.PRNGKey(0))), a)
    assert not np.array_equal(np.asarray(act({**obs, "proprio": obs["proprio"].at[0:6].add(3.0)},
                                             jax.random.PRNGKey(0))), a)


def test_relative_perception_reads_the_offsets_without_where_the_arm_is():
    """relative_perception=True: the predicted goal offsets ignore p_t's joint angles, velocities and TCP position
    (what locates the arm) and still read its TCP orientation and gripper width."""
    cfg = dataclasses.replace(TINY, relative_perception=True)
    policy = VisualPolicy(cfg, VisualPolicy.init_params(cfg, jax.random.PRNGKey(2)), _policy().norm)
    obs = _obs(np.random.default_rng(6))
    args = lambda p: (obs["image"][None], p[None], obs["task"][None])
    base = np.asarray(policy.goal_offsets(*args(obs["proprio"]))[0])
    moved = obs["proprio"].at[0:15].add(2.0)  # q, qdot and the TCP's position
    np.testing.assert_array_equal(np.asarray(policy.goal_offsets(*args(moved))[0]), base)
    for i in (16, 19):  # a quaternion component, the gripper width
        assert not np.array_equal(np.asarray(policy.goal_offsets(*args(obs["proprio"].at[i].add(2.0)))[0]), base)


def test_world_goals_move_the_offsets_exactly_with_the_tcp():
    """world_goals=True (with relative perception): moving the TCP by d moves the predicted grasp and release offsets
    by exactly -d (the yaw offset stays); the reference the offsets are taken against is the TCP's pose."""
    cfg = dataclasses.replace(TINY, relative_perception=True, world_goals=True)
    policy = VisualPolicy(cfg, VisualPolicy.init_params(cfg, jax.random.PRNGKey(4)), _policy().norm)
    obs = _obs(np.random.default_rng(7))
    p0 = obs["proprio"].at[15:19].set(jnp.array([1.0, 0.0, 0.0, 0.0]))  # TCP yaw 0
    args = lambda p: (obs["image"][None], p[None], obs["task"][None])
    off0, yaw0 = (np.asarray(v) for v in policy.goal_offsets(*args(p0)))
    d = np.array([0.03, -0.02, 0.05], np.float32)
    off1, yaw1 = (np.asarray(v) for v in policy.goal_offsets(*args(p0.at[12:15].add(d))))
    np.testing.assert_allclose(off1 - off0, -np.stack([d, d])[None], atol=1e-5)
    np.testing.assert_allclose(yaw1, yaw0, atol=1e-6)
    turn = 0.3  # about z: quaternion (cos t/2, 0, 0, sin t/2); the yaw the offsets are taken against
    turned = p0.at[15:19].set(jnp.array([np.cos(turn / 2), 0.0, 0.0, np.sin(turn / 2)]))
    ref = np.asarray(tcp_reference(jnp.stack([p0, turned])))
    np.testing.assert_allclose(ref[:, 6] * 0.1, [0.0, turn], atol=1e-6)
    np.testing.assert_allclose(ref[:, :3] * 0.1, np.stack([p0[12:15]] * 2), atol=1e-6)
    with pytest.raises(ValueError, match="world_goals"):
        VisualPolicyConfig(goal_offsets=False, world_goals=True)


@pytest.mark.parametrize("name", ["visual_pi0", "visual_pi0_wrist", "visual_pi0_dagger"])
def test_the_shipped_pi0_loads_with_its_recorded_hash_and_spec(name):
    """The embedded default (assets/policies/visual_pi0) and the checkpoints beside it (two views; two views after
    DAgger): the weights' SHA-256 is the one its README records (and policy.json, which `load` checks), phi's spec
    is recorded, it is small, and it acts on a camera image (and the wrist camera's, where it has that view)."""
    import hashlib
    import re

    from irr_jax.encoders import EmbeddingSpec
    from irr_jax.policies.visual import default_checkpoint

    d = default_checkpoint().parent / name
    digest = hashlib.sha256((d / "policy.safetensors").read_bytes()).hexdigest()
    readme = (d / "README.md").read_text()
    assert re.search(r"sha256[^0-9a-f]*([0-9a-f]{64})", readme).group(1) == digest
    assert (d / "policy.safetensors").stat().st_size < 20e6
    policy = VisualPolicy.load(d)
    meta = json.loads((d / "policy.json").read_text())
    assert policy.embedding_spec() == EmbeddingSpec(**meta["phi"]["spec"])
    assert policy.embedding_spec().encoder == policy.config.encoder and policy.config.image_size == 96
    obs = {"image": jnp.zeros((96, 96, 3), jnp.uint8) + 120, "proprio": jnp.zeros(20).at[14].set(0.35),
           "task": jnp.zeros(4).at[0].set(1.0)}
    assert policy.config.wrist == (name != "visual_pi0")
    if policy.config.wrist:
        obs["wrist_image"] = jnp.zeros((96, 96, 3), jnp.uint8) + 90
    assert np.all(np.isfinite(np.asarray(jax.jit(policy.__call__)(obs, jax.random.PRNGKey(0)))))
