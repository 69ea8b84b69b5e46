"""Demonstrations: the teleoperation stand-in, session collection on the real cell, and the LeRobot v3.0 dataset
written with pyarrow + PyAV and read back by the same reader a user's real recordings go through."""

from __future__ import annotations

import json

import numpy as np
import pytest

from irr_jax.data import DatasetError, DatasetWriter, DemoDataset, EpisodeRecord


def _synthetic(rng, t, size=32, task="put the green cube into the container"):
    # smooth frames (a moving gradient): what video codecs are for, unlike noise
    yy, xx = np.mgrid[0:size, 0:size]
    frames = np.stack([np.stack([(xx * 4 + 7 * k) % 256, (yy * 4) % 256, np.full_like(xx, 30 + 5 * k)], -1)
                       for k in range(t)]).astype(np.uint8)
    return EpisodeRecord(frames=frames, state=rng.normal(size=(t, 20)).astype(np.float32),
                         action=rng.normal(size=(t, 7)).astype(np.float32), task=task,
                         executed_action=rng.normal(size=(t, 7)).astype(np.float32), clipped=rng.random(t) < 0.3,
                         window_frame=np.arange(t) >= t - 3, phase=np.minimum(np.arange(t) // 4, 2),
                         session=int(rng.integers(5)), seed=3, layout=rng.normal(size=10).astype(np.float32),
                         cause="success", success=True, extra={"teleop_speed_m_per_step": 0.006})


def write_synthetic(root, episodes: int, other_task: int) -> list[EpisodeRecord]:
    """`episodes` synthetic episodes of 8, 9, ... frames written to root (episode `other_task` has a second task)."""
    rng = np.random.default_rng(0)
    eps = [_synthetic(rng, 8 + e, task="put the green cube into the container" if e != other_task else "other task")
           for e in range(episodes)]
    with DatasetWriter(root, fps=5, image_size=32, robot_type="comau_racer3_hande") as w:
        for ep in eps:
            w.add_episode(ep)
    return eps


def test_dataset_round_trip_and_layout(tmp_path):
    eps = write_synthetic(tmp_path / "ds", 4, other_task=2)
    root = tmp_path / "ds"
    for rel in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                "data/chunk-000/file-000.parquet",
                "videos/observation.images.third_person/chunk-000/file-000.mp4"):
        assert (root / rel).is_file(), rel
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 5
    assert info["total_episodes"] == 4 and info["total_frames"] == sum(8 + e for e in range(4))
    assert info["features"]["observation.images.third_person"]["shape"] == [32, 32, 3]
    stats = json.loads((root / "meta/stats.json").read_text())
    assert np.asarray(stats["observation.images.third_person"]["mean"]).shape == (3, 1, 1)
    np.testing.assert_allclose(stats["action"]["mean"], np.concatenate([e.action for e in eps]).mean(0), rtol=1e-5)

    ds = DemoDataset(root)
    assert ds.num_episodes == 4 and ds.tasks == {0: "put the green cube into the container", 1: "other task"}
    for e, ep in enumerate(eps):
        got = ds.episode(e)
        np.testing.assert_array_equal(got["observation.state"], ep.state)
        np.testing.assert_array_equal(got["action"], ep.action)
        np.testing.assert_array_equal(got["clipped"], ep.clipped)
        np.testing.assert_array_equal(got["frame_index"], np.arange(len(ep.state)))
        np.testing.assert_allclose(got["timestamp"], np.arange(len(ep.state)) / 5, atol=1e-6)
        assert int(got["task_index"][0]) == (1 if e == 2 else 0)
        assert got["frames"].shape == ep.frames.shape
        assert np.abs(got["frames"].astype(int) - ep.frames).mean() < 3.0  # lossy H.264 at crf 15, grey levels
        meta = got["meta"]
        assert meta["session"] == ep.session and meta["cause"] == "success" and meta["window_frames"] == [
            len(ep.state) - 3, len(ep.state) - 2, len(ep.state) - 1]
        np.testing.assert_allclose(meta["layout"], ep.layout, rtol=1e-6)
        assert ds.window_frames(e).shape == (3, 32, 32, 3)
    with pytest.raises(IndexError):
        ds.episode(4)


def test_writer_refuses_bad_input_and_existing_data(tmp_path):
    rng = np.random.default_rng(1)
    with DatasetWriter(tmp_path / "ds", fps=5, image_size=32) as w:
        bad = _synthetic(rng, 6)
        bad.frames = bad.frames[:, :16]
        with pytest.raises(ValueError, match="frames must be uint8"):
            w.add_episode(bad)
        w.add_episode(_synthetic(rng, 6))
    with pytest.raises(FileExistsError, match="not empty"):
        DatasetWriter(tmp_path / "ds", fps=5, image_size=32)
    with pytest.raises(ValueError, match="even"):
        DatasetWriter(tmp_path / "odd", fps=5, image_size=33)


def test_corrupted_and_truncated_files_are_clear_errors(tmp_path):
    rng = np.random.default_rng(2)
    with DatasetWriter(tmp_path / "ds", fps=5, image_size=32) as w:
        for t in (10, 12):
            w.add_episode(_synthetic(rng, t))
    root = tmp_path / "ds"
    with pytest.raises(DatasetError, match="no meta/info.json"):
        DemoDataset(tmp_path)
    video = root / "videos/observation.images.third_person/chunk-000/file-000.mp4"
    raw = video.read_bytes()
    video.write_bytes(raw[: len(raw) // 2])  # truncated mid-file
    with pytest.raises(DatasetError, match="file-000.mp4"):
        DemoDataset(root).episode(1)
    video.write_bytes(raw)
    data = root / "data/chunk-000/file-000.parquet"
    data.write_bytes(b"PAR1 not really")
    with pytest.raises(DatasetError, match="not a readable parquet"):
        DemoDataset(root).episode(0, images=False)
    info = root / "meta/info.json"
    meta = json.loads(info.read_text())
    info.write_text(json.dumps({**meta, "codebase_version": "v2.1"}))
    with pytest.raises(DatasetError, match="v2.1"):
        DemoDataset(root)
    info.write_text(json.dumps({**meta, "total_frames": 99}))
    with pytest.raises(DatasetError, match="total_frames"):
        DemoDataset(root)


@pytest.mark.parametrize("column, values, message", [
    ("observation.state", lambda n: [[0.0] * 19] * n, r"observation.state rows have shape \[19\]; .* declares \[20\]"),
    ("observation.state", lambda n: [[0.0] * (19 + i % 2) for i in range(n)], "observation.state rows have"),
    ("action", lambda n: [["a"] * 7] * n, "action holds .* values; meta/info.json declares float32"),
])
def test_columns_that_break_their_declared_feature_are_refused(column, values, message, tmp_path):
    """Issue 46 point 7: a file whose observation.state has 19 values where 20 are declared, or whose actions are
    strings, is a DatasetError naming the file and the feature (it used to pass the reader)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    write_synthetic(tmp_path / "ds", 2, other_task=-1)
    path = tmp_path / "ds" / "data/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    i = table.column_names.index(column)
    pq.write_table(table.set_column(i, column, pa.array(values(table.num_rows))), path)
    with pytest.raises(DatasetError, match=message) as e:
        DemoDataset(tmp_path / "ds").episode(0, images=False)
    assert "file-000.parquet" in str(e.value)


def test_collect_sessions_on_the_cell(tmp_path):
    """Collection on the real rendering env: per-step records, sessions with their own conditions, failures kept,
    the window frames labelled, the same seed giving the same demonstrations."""
    from irr_jax.data.collect import CollectConfig, collect, collect_in_memory

    cfg = CollectConfig(sessions=2, per_session=2, image_size=32, seed=5, episode_time_s=30.0)  # 150 steps
    summary = collect(cfg, tmp_path / "a", progress=False)
    assert summary["episodes"] == 4 and sum(summary["causes"].values()) == 4
    ds = DemoDataset(tmp_path / "a")
    sessions = [ds.episodes[i]["session"] for i in range(4)]
    assert sessions == [0, 0, 1, 1]
    for i in range(4):
        ep = ds.episode(i)
        m = ds.episodes[i]
        t = len(ep["action"])
        assert ep["frames"].shape == (t, 32, 32, 3) and ep["observation.state"].shape == (t, 20)
        assert m["cause"] in summary["causes"] and m["success"] == (m["cause"] == "success")
        assert len(m["window_frames"]) == 3 and m["window_frames"][-1] == t - 1  # the window ends the episode
        assert ds.tasks[int(ep["task_index"][0])] == "put the green cube into the container"
        # executed action: S's output, never larger than its bounds (30 mm per step)
        assert np.abs(ep["executed_action"][:, :3]).max() <= 0.03 + 1e-6
    # demonstrations of one session share the scene's conditions, those of two sessions differ
    first = [ds.episode(i)["frames"][0].astype(float) for i in range(4)]
    table = (slice(20, 32), slice(0, 32))
    assert np.abs(first[0][table] - first[1][table]).mean() < np.abs(first[0][table] - first[2][table]).mean()
    # the same seed again, into memory: the same demonstrations behind the same reader interface
    demos, again = collect_in_memory(cfg, progress=False)
    assert again["causes"] == summary["causes"] and again["frames"] == summary["frames"]
    for i in range(4):
        for key in ("session", "cause", "success", "window_frames", "env_task_id", "teleop_misgrasp"):
            assert demos.episodes[i][key] == ds.episodes[i][key], key
        mem, disk = demos.episode(i), ds.episode(i)
        for key in ("observation.state", "action", "phase", "window_frame"):
            np.testing.assert_array_equal(mem[key], disk[key])
        # raw vs H.264 (crf 15, yuv420p chroma) of a textured table at 32 px
        assert np.abs(mem["frames"].astype(int) - disk["frames"]).mean() < 6.0
        np.testing.assert_array_equal(demos.window_frames(i), mem["frames"][mem["window_frame"]])
    with pytest.raises(IndexError):
        demos.episode(4)


def test_dart_pushes_move_the_arm_and_leave_the_label_the_operators():
    """With perturbation the arm executes the operator's command plus a push; the recorded action is the command."""
    import dataclasses

    from irr_jax.data.collect import CollectConfig, episode_records
    from irr_jax.data.perturbation import PerturbationConfig

    cfg = CollectConfig(sessions=1, per_session=2, image_size=32, seed=5, episode_time_s=30.0)  # shares a compile
    clean = list(episode_records(cfg, progress=False))
    pushed = list(episode_records(dataclasses.replace(cfg, perturbation=PerturbationConfig(rate=1.0)),
                                  progress=False))
    for a, b in zip(clean, pushed, strict=True):
        np.testing.assert_array_equal(a.action[0], b.action[0])  # the same operator, the same first command
        shift = np.linalg.norm(b.executed_action[0, :3] - a.executed_action[0, :3])
        assert 0.004 - 1e-4 <= shift <= 0.010 + 1e-4, shift  # ... executed with a 4-10 mm push
        assert b.extra["perturbed_steps"] == len(b.frames) - 1 and "perturbed_steps" not in a.extra
        assert not np.array_equal(a.state[5], b.state[5])  # and the arm went elsewhere


def test_demos_perturb_rate_flag(monkeypatch, tmp_path):
    import irr_jax.cli.demos as demos_cli  # the name the command calls (bound at its import)
    import irr_jax.data.collect as collect_mod
    from irr_jax.cli import main

    seen = []
    monkeypatch.setattr(demos_cli, "collect", lambda cfg, out, overwrite=False: seen.append(cfg) or {"episodes": 0})
    assert main(["demos", "--out", str(tmp_path / "d"), "--perturb-rate", "0.04"]) == 0
    assert seen[0].perturbation.rate == 0.04 and not collect_mod.CollectConfig().perturbation.enabled
    assert main(["demos", "--out", str(tmp_path / "d"), "--perturb-rate", "2"]) != 0  # refused: not a probability


def test_teleop_is_slower_and_human_like():
    """Styles vary per demonstration; the operator pauses and moves at 4-10 mm per step, not the expert's 25."""
    import jax
    import jax.numpy as jnp

    from irr_jax.data.teleop import TeleopConfig, TeleopState, sample_style, teleop_step

    styles = jax.vmap(sample_style)(jax.random.split(jax.random.PRNGKey(0), 64))
    assert float(styles.speed.min()) >= 0.004 and float(styles.speed.max()) <= 0.010
    assert 0 < int(styles.misgrasp.sum()) < 64
    obs = {"proprio": jnp.zeros(20).at[12:15].set(jnp.array([0.4, 0.0, 0.4])).at[15].set(1.0).at[19].set(0.05),
           "privileged": jnp.zeros(17).at[0:3].set(jnp.array([0.5, 0.1, 0.165])).at[3].set(1.0),
           "task": jnp.zeros(4), "time": jnp.zeros(1)}
    style = jax.tree.map(lambda v: v[0], styles).replace(pause_rate=jnp.float32(0.0))
    _, a = teleop_step(TeleopState.initial(), obs, style, jax.random.PRNGKey(1))
    assert 0.004 * 0.75 - 1e-6 <= float(jnp.linalg.norm(a[:3])) <= 0.010 * 1.25 + 1e-6
    paused = style.replace(pause_rate=jnp.float32(1.0))
    state, a = teleop_step(TeleopState.initial(), obs, paused, jax.random.PRNGKey(1))
    assert float(jnp.abs(a[:6]).max()) == 0.0 and int(state.pause_left) >= 1
    with pytest.raises(ValueError, match="speed"):
        TeleopConfig(speed_m_per_step=(0.01, 0.001)).validate()


def test_collect_config_takes_every_env_task_with_an_instruction():
    from irr_jax.data.collect import INSTRUCTIONS, CollectConfig, instruction

    for task in INSTRUCTIONS:  # task 2 (two containers) too: it was refused by a check against the task-id table
        assert CollectConfig(task=task).validate().task == task
    assert instruction("cube_to_target_container", 1) == "put the green cube into the orange container"
    with pytest.raises(ValueError, match="task must be one of"):
        CollectConfig(task="cube_to_target_container/container").validate()


def test_demos_shift_flag_sets_each_sessions_conditions(monkeypatch, tmp_path, capsys):
    """`irr-jax demos --shift camera`: the sessions' conditions from RQ4's camera shift; an unknown shift refused."""
    import irr_jax.cli.demos as demos_cli
    import irr_jax.data.collect as collect_mod
    from irr_jax.cli import main
    from irr_jax.envs.randomize_config import SHIFTS

    seen = []  # the command's call of the library's collect (irr_jax.cli.demos holds its own name for it)
    monkeypatch.setattr(demos_cli, "collect", lambda cfg, out, overwrite=False: seen.append(cfg) or {"episodes": 0})
    assert main(["demos", "--out", str(tmp_path / "d"), "--shift", "camera"]) == 0
    assert seen[0].session_randomization == SHIFTS["camera"] != collect_mod.CollectConfig().session_randomization
    assert main(["demos", "--out", str(tmp_path / "d")]) == 0
    assert seen[1].session_randomization == collect_mod.CollectConfig().session_randomization
    assert main(["demos", "--out", str(tmp_path / "d"), "--shift", "fog"]) == 2
    assert "invalid choice: 'fog'" in capsys.readouterr().err
