"""DAgger rows (`irr_jax.imitation.relabel`): the expert's labels on a policy's own states, the file, and training on
them beside the demos (`train(..., relabelled=, init=)`)."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from _tiny_visual import TINY, tiny_visual_policy

from irr_jax.data import DatasetWriter, EpisodeRecord
from irr_jax.envs import kinematics as kin
from irr_jax.envs.config import TABLE_HEIGHT
from irr_jax.envs.termination import CUBE_HALF
from irr_jax.imitation.relabel import (
    RelabelConfig,
    expert_chunk,
    load_relabelled,
    offset_labels,
    relabelled_rollouts,
    save_relabelled,
    tcp_yaw_of_grasp,
)
from irr_jax.imitation.train import TrainConfig, tcp_yaw, train
from irr_jax.policies.scripted import R_DOWN, ScriptConfig
from irr_jax.policies.visual import GOAL_OFFSET_SCALE, VisualPolicy

CFG = RelabelConfig(episodes=3, batch=2, episode_time_s=1.6, expert_fraction=0.5, seed=4)


def _policy(seed=0):
    return tiny_visual_policy(seed, action_std=0.01)


@pytest.fixture(scope="module")
def rollouts():
    """Rows of 3 tiny-policy rollouts (2 batches of one compiled rollout), twice with one seed."""
    policy = _policy()
    return policy, relabelled_rollouts(policy, CFG, progress=False), relabelled_rollouts(policy, CFG, progress=False)


def test_grasp_yaw_label_is_the_yaw_of_the_frame_the_expert_turns_to():
    cube_yaw = np.array([0.0, 0.3, -0.7, 1.2, 2.9])
    quats = np.stack([np.asarray(kin.yaw_quat(jnp.float32(y))) for y in cube_yaw])
    for q, want in zip(quats, tcp_yaw_of_grasp(quats), strict=True):
        folded = float(np.angle(np.exp(1j * 4 * kin.quat_yaw(jnp.asarray(q))))) / 4  # the cube yaw in [-pi/4, pi/4]
        mat = np.asarray(kin.so3_exp(jnp.array([0.0, 0.0, folded])) @ R_DOWN)
        got = tcp_yaw(np.asarray(kin.mat_to_quat(jnp.asarray(mat))))
        assert np.angle(np.exp(1j * (got - want))) == pytest.approx(0.0, abs=1e-5)


def test_offset_labels_point_to_the_cube_then_back_to_where_the_holding_began():
    s = ScriptConfig()
    cube0 = np.array([0.40, -0.10, TABLE_HEIGHT + CUBE_HALF])
    # approach (open), descend, grasp (fingers at the cube's width around it), lift by 5 cm carrying the cube;
    # a first close on nothing 10 cm away (fingers pass the cube's width): that is not holding
    tcp = np.array([[0.30, -0.10, 0.20], [0.38, -0.10, 0.10], [0.40, -0.10, TABLE_HEIGHT + 0.006],
                    [0.40, -0.10, TABLE_HEIGHT + 0.006], [0.40, -0.10, TABLE_HEIGHT + 0.056]])
    width = np.array([2 * CUBE_HALF, 0.08, 0.08, 2 * CUBE_HALF, 2 * CUBE_HALF])
    cube = np.tile(cube0, (5, 1))
    cube[4, 2] += 0.05
    quat = np.tile(np.asarray(kin.yaw_quat(jnp.float32(0.2))), (5, 1))
    yaw = np.array([0.5, 0.4, 0.3, 0.3, 0.3])
    box = np.tile([0.1, -0.45, 0.0], (5, 1))
    lab = offset_labels(tcp, yaw, width, cube, quat, box, s) * GOAL_OFFSET_SCALE
    grasp_point = np.array([0.40, -0.10, TABLE_HEIGHT + s.grasp_height])
    np.testing.assert_allclose(lab[:3, 0:3], grasp_point - tcp[:3], atol=1e-6)  # row 0 closes on nothing
    np.testing.assert_allclose(lab[3:, 0:3], tcp[3] - tcp[3:], atol=1e-6)  # back to the holding's first row
    release = np.concatenate([box[:, :2], np.full((5, 1), TABLE_HEIGHT + s.release_height)], 1)
    np.testing.assert_allclose(lab[:, 3:6], release - tcp, atol=1e-6)
    want_yaw = np.angle(np.exp(1j * (tcp_yaw_of_grasp(quat[:1])[0] - yaw[:3])))
    np.testing.assert_allclose(lab[:3, 6], want_yaw, atol=1e-6)
    np.testing.assert_allclose(lab[3:, 6], 0.0, atol=1e-6)


def test_rollout_rows_carry_the_experts_labels_and_are_seeded(rollouts, tmp_path):
    policy, (rows, summary), (again, _) = rollouts
    n = summary["rows"]
    assert summary["episodes"] == 3 and n == len(rows["frames"]) > 0
    assert rows["frames"].shape == (n, 56, 56, 3) and rows["frames"].dtype == np.uint8
    assert rows["target"].shape == (n, 5, 7) and rows["offsets"].shape == (n, 7)
    assert rows["privileged"].shape == (n, 17)  # what the labeller saw, kept beside the labels
    assert sorted(set(rows["episode"].tolist())) == [0, 1, 2]
    assert 0 < rows["expert"].mean() < 1  # beta 0.5: both executors ran
    for k in rows:  # the same seed: the same rows
        np.testing.assert_array_equal(rows[k], again[k])
    # each row's target is the expert's chunk at that row's state: at the first row, the reset state
    first = rows["episode"] == 0
    assert np.abs(rows["target"][first][0, :, :3]).max() <= CFG.label_speed_m_per_step + 1e-6
    assert set(np.unique(rows["target"][..., 6]).tolist()) <= {-1.0, 1.0}
    # the file round-trips, and refuses what it is not
    path = save_relabelled(tmp_path / "r.npz", rows, summary)
    back = load_relabelled(path, task_dim=4)
    for k in ("frames", "state", "task", "target", "offsets", "episode"):
        np.testing.assert_array_equal(back[k], rows[k])
    with pytest.raises(ValueError, match="wrist_frames"):
        load_relabelled(path, wrist=True)
    with pytest.raises(ValueError, match="task one-hot"):
        load_relabelled(path, task_dim=3)
    np.savez(tmp_path / "other.npz", frames=rows["frames"])
    with pytest.raises(ValueError, match="not a relabelled"):
        load_relabelled(tmp_path / "other.npz")
    with pytest.raises(FileNotFoundError, match="no relabelled"):
        load_relabelled(tmp_path / "missing.npz")


def test_expert_chunk_moves_at_the_labelling_speed():
    obs = {"proprio": jnp.zeros(20).at[12:15].set(jnp.array([0.3, 0.0, 0.2])).at[15].set(0.0).at[16].set(1.0)
           .at[19].set(0.08), "privileged": jnp.zeros(17).at[0:3].set(jnp.array([0.45, -0.1, 0.02])).at[3].set(1.0),
           "task": jnp.zeros(4).at[0].set(1.0)}
    chunk = np.asarray(expert_chunk(obs, CFG))
    assert chunk.shape == (5, 7)
    np.testing.assert_allclose(np.linalg.norm(chunk[:, :3], axis=-1), CFG.label_speed_m_per_step, rtol=1e-4)
    assert chunk[0, 0] > 0 and chunk[0, 1] < 0  # toward the cube


def test_relabel_config_refuses_bad_values():
    with pytest.raises(ValueError, match="expert_fraction"):
        RelabelConfig(expert_fraction=1.5).validate()
    with pytest.raises(ValueError, match="episodes"):
        RelabelConfig(episodes=0).validate()
    with pytest.raises(ValueError, match="release_tolerance_m"):
        RelabelConfig(release_tolerance_m=0.08).validate()
    with pytest.raises(ValueError, match="label speeds"):
        RelabelConfig(label_speed_m_per_step=0.0).validate()
    with pytest.raises(ValueError, match="cube_to_container"):
        relabelled_rollouts(_policy(), CFG, task="cube_to_fixture", progress=False)


def test_training_takes_the_relabelled_rows_and_starts_from_a_policy(rollouts, tmp_path):
    policy, (rows, summary), _ = rollouts
    rng = np.random.default_rng(0)
    with DatasetWriter(tmp_path / "ds", fps=5, image_size=56) as w:
        for e in range(4):
            t = 10
            w.add_episode(EpisodeRecord(frames=rng.integers(0, 255, (t, 56, 56, 3)).astype(np.uint8),
                                        state=rng.normal(size=(t, 20)).astype(np.float32),
                                        action=np.zeros((t, 7), np.float32), task="put the green cube into the "
                                        "container", session=e % 2, phase=np.zeros(t, np.int64), success=True,
                                        cause="success"))
    path = save_relabelled(tmp_path / "r.npz", rows, summary)
    cfg = TrainConfig(epochs=1, time_budget_s=0, batch_size=8, warmup_steps=1, val_sessions=(1,), shift_px=0,
                      gripper_weight=3.0)
    out = train(tmp_path / "ds", tmp_path / "run", cfg, TINY, progress=False, evaluate_layouts=(),
                relabelled=(path,), init=policy)
    assert out["train_frames"] == 20 and out["relabelled_rows"] == summary["rows"]
    assert out["steps"] == (20 + summary["rows"]) // 8 and out["init"] == "given"
    trained = VisualPolicy.load(tmp_path / "run/policy")
    assert trained.meta["relabelled"] == [str(path)]
    np.testing.assert_array_equal(trained.norm.action_std, policy.norm.action_std)  # the init's normalization
    with pytest.raises(ValueError, match="gripper_weight"):
        TrainConfig(gripper_weight=0.0).validate()
    with pytest.raises(ValueError, match="config differs"):
        train(tmp_path / "ds", tmp_path / "bad", cfg, dataclasses.replace(TINY, keypoints=2), progress=False,
              evaluate_layouts=(), init=policy)
