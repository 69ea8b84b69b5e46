"""The wrist camera (a second view): it rides on the Hand-E, sees the cube in the gripper, and every consumer that
records images can pick it; one bank takes one camera's frames."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.envs import make
from irr_jax.envs.assets import load_eval_layouts
from irr_jax.envs.render import make_renderer


def test_wrist_camera_moves_with_the_gripper_and_looks_down_the_fingers(env):
    """Its pose follows the TCP (a fixed camera's does not), it points down at the table, and the cube held between
    the fingers fills the image's lower middle in cube green."""
    wrist = make_renderer(env.mj_model, "wrist", 32, 32, shadows=False)
    fixed = make_renderer(env.mj_model, "third_person", 32, 32, shadows=False)
    s = env.reset_to_layout(jnp.asarray(load_eval_layouts("cube_to_container")[0]))
    d0 = s.pipeline_state.data
    q = d0.qpos.at[0].add(0.3)  # joint 1 turned: the gripper elsewhere
    fr0 = env.frames(d0)
    fr1 = env.frames(d0.replace(qpos=q))
    p = wrist.default_params()
    (o0, r0), (o1, _) = wrist.camera_pose(fr0, p), wrist.camera_pose(fr1, p)
    assert float(jnp.linalg.norm(o1 - o0)) > 0.05
    np.testing.assert_allclose(fixed.camera_pose(fr0, p)[0], fixed.camera_pose(fr1, p)[0], atol=1e-6)
    view = -np.asarray(r0)[:, 2]  # MuJoCo cameras look along their -z
    assert view[2] < -0.9  # down at the table, the gripper pointing down at home
    # the cube put between the fingertips: lower middle of the wrist image turns green
    tcp = fr0.site_xpos[env.ids.tcp_site]
    cube = d0.qpos.at[env.ids.cube_qpos:env.ids.cube_qpos + 3].set(tcp)
    img = np.asarray(wrist(d0.replace(qpos=cube), p)["rgb"]).astype(int)
    patch = img[20:32, 10:22]
    green = (patch[..., 1] > patch[..., 0] + 40) & (patch[..., 1] > patch[..., 2] + 40)
    assert green.mean() > 0.2, green.mean()


def test_the_camera_is_chosen_and_checked_where_images_are_recorded():
    from irr_jax.benchmarks.nearmiss import NearMissConfig
    from irr_jax.data.collect import CollectConfig

    with pytest.raises(ValueError, match="render_camera must be one of"):
        make("cube_to_container", render_camera="top")
    with pytest.raises(ValueError, match="camera must be one of"):
        CollectConfig(camera="top").validate()
    with pytest.raises(ValueError, match="camera must be one of"):
        NearMissConfig(camera="top").validate()
    assert make("cube_to_container", camera=True, render_size=16, render_camera="wrist").renderer is not None
    # a sitting moves the third-person camera, not the one bolted to the gripper; light and colours change for both
    tp, wr = CollectConfig().scene_randomization, CollectConfig(camera="wrist").scene_randomization
    assert tp.camera_pos_std > 0 and tp.camera_rot_std > 0
    assert wr.camera_pos_std == 0 and wr.camera_rot_std == 0
    assert (wr.light_dir_std, wr.object_color_std) == (tp.light_dir_std, tp.object_color_std) != (0, 0)


def test_one_bank_takes_one_cameras_frames():
    from irr_jax.data.concat import ConcatDemos, SelectDemos

    class Source:
        def __init__(self, root, camera):
            self.root, self.camera = root, camera
            self.episodes = [{"episode_index": 0, "session": 0}]

    with pytest.raises(ValueError, match="different cameras"):
        ConcatDemos([Source("a", "observation.images.third_person"), Source("b", "observation.images.wrist")])
    both = ConcatDemos([Source("a", "observation.images.wrist"), Source("b", "observation.images.wrist")])
    assert both.camera == "observation.images.wrist"
    assert SelectDemos(Source("c", "observation.images.wrist"), first=1).camera == "observation.images.wrist"


def test_the_learner_renders_the_reward_from_the_banks_camera(tmp_path):
    """irr-jax train --reward irr reads the bank report's camera (no report, or none named: third-person)."""
    import json

    from irr_jax.cli.train import bank_camera
    from irr_jax.experiments.reward_preparation import read_bank_report as bank_report

    bank = tmp_path / "bank"
    assert bank_camera(bank_report(str(bank)), str(bank)) == "third_person"
    (tmp_path / "bank.report.json").write_text(json.dumps({"camera": "observation.images.wrist"}))
    assert bank_camera(bank_report(str(bank)), str(bank)) == "wrist"
    (tmp_path / "bank.report.json").write_text(json.dumps({"camera": None}))
    assert bank_camera(bank_report(str(bank)), str(bank)) == "third_person"
    (tmp_path / "bank.report.json").write_text(json.dumps({"camera": "observation.images.top"}))
    with pytest.raises(ValueError, match="names camera"):
        bank_camera(bank_report(str(bank)), str(bank))


def test_the_env_serves_both_views_and_the_wrist_ignores_the_sittings_camera_jitter():
    """wrist_image=True: obs carries the third-person image and the wrist camera's (policy_obs passes both on); a
    scene whose third-person camera is moved changes that view only; the flag without rendering is refused."""
    with pytest.raises(ValueError, match="wrist_image=True needs render=True"):
        make("cube_to_container", wrist_image=True)
    with pytest.raises(ValueError, match="wrist_image=True needs render=True"):
        make("cube_to_container", render=True, render_camera="wrist", wrist_image=True)
    env = make("cube_to_container", render=True, render_size=16, render_shadows=False, wrist_image=True)
    assert env.observation_size["wrist_image"] == (16, 16, 3)
    s = env.reset_to_layout(jnp.asarray(load_eval_layouts("cube_to_container")[0]))
    obs = env.policy_obs(s)
    assert obs["image"].shape == obs["wrist_image"].shape == (16, 16, 3)
    assert not np.array_equal(np.asarray(obs["image"]), np.asarray(obs["wrist_image"]))
    wrist = make_renderer(env.mj_model, "wrist", 16, 16, shadows=False)
    cs = s.pipeline_state
    np.testing.assert_array_equal(np.asarray(obs["wrist_image"]), np.asarray(wrist(cs.data, cs.scene)["rgb"]))
    moved = cs.replace(scene=cs.scene.replace(cam_offset=jnp.array([0.05, -0.05, 0.05])))
    again = env._obs(moved)
    np.testing.assert_array_equal(np.asarray(again["wrist_image"]), np.asarray(obs["wrist_image"]))
    assert not np.array_equal(np.asarray(again["image"]), np.asarray(obs["image"]))


def test_both_cameras_record_one_episode_in_two_views(tmp_path):
    """`--camera both`: the wrist frames of the very same steps as a second video feature, so the two-view pi_0's
    data needs no second run to agree with the first; on this CPU the recording is a one-camera run's, seed for
    seed, frames included."""
    from irr_jax.data import DemoDataset
    from irr_jax.data.collect import CollectConfig, collect, episode_records
    from irr_jax.data.lerobot_format import DatasetWriter, EpisodeRecord, camera_key
    from irr_jax.imitation.training_rows import wrist_source

    cfg = CollectConfig(sessions=1, per_session=2, image_size=32, seed=5, episode_time_s=30.0)  # test_data's compile
    collect(dataclasses.replace(cfg, both_cameras=True), tmp_path / "both", progress=False)
    ds = DemoDataset(tmp_path / "both")
    assert ds.cameras == [camera_key("third_person"), camera_key("wrist")]
    assert wrist_source(ds, None) == (ds, camera_key("wrist"))
    alone = list(episode_records(dataclasses.replace(cfg, camera="wrist"), progress=False))  # a wrist-only run
    for i, rec in enumerate(alone):
        ep = ds.episode(i)
        np.testing.assert_array_equal(ep["action"], rec.action)  # the same recording, step for step
        np.testing.assert_array_equal(ep["observation.state"], rec.state)
        third, wrist = ds.frames(i), ds.frames(i, camera=camera_key("wrist"))
        assert third.shape == wrist.shape == rec.frames.shape
        # every frame the wrist run's through H.264, the reset frame too (rendered in the session's scene)
        per_frame = np.abs(wrist.astype(int) - rec.frames).reshape(len(wrist), -1).mean(1)
        assert per_frame.max() < 6.0, per_frame.argmax()
        assert np.abs(third.astype(int) - wrist).mean() > 20.0  # the other view
    with pytest.raises(ValueError, match="camera must be 'third_person'"):
        CollectConfig(camera="wrist", both_cameras=True).validate()
    with DatasetWriter(tmp_path / "w", fps=5, image_size=32, more_cameras=(camera_key("wrist"),)) as w:
        with pytest.raises(ValueError, match="the dataset's cameras are"):
            w.add_episode(EpisodeRecord(frames=alone[0].frames, state=alone[0].state, action=alone[0].action,
                                        task="t"))


def test_a_video_scored_by_a_wrist_bank_must_film_the_wrist(tmp_path, capsys):
    """irr-jax video --bank: a bank of wrist-camera endpoints scores wrist frames only (one line, exit 2 otherwise)."""
    import json

    from irr_jax.cli import main

    (tmp_path / "bank.report.json").write_text(json.dumps({"camera": "observation.images.wrist"}))
    argv = ["video", "--bank", str(tmp_path / "bank"), "--phi", str(tmp_path / "phi"), "--out", str(tmp_path / "v")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: the bank {tmp_path / 'bank'} holds wrist-camera endpoints and the video films the "
                   "third_person camera: pass --camera wrist"]
