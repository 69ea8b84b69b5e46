"""VIP, the external reward: its objective against a hand computation, the segment sampler's ranges, learning on
synthetic demo videos (d falls along held-out demos), save/load, r_T for the learner and `irr-jax train-vip`."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.cli import main
from irr_jax.data.lerobot_format import DatasetWriter, EpisodeRecord
from irr_jax.envs import TerminationCause
from irr_jax.external import VIPConfig, VIPEncoder, train_vip, vip_loss, vip_score, vip_terminal_reward
from irr_jax.external.vip import sample_segments

TINY = VIPConfig(image_size=16, channels=(8, 8), dim=8, batch_size=16, steps=250, learning_rate=3e-3, shift=1,
                 holdout=0.25)


def _videos(rng, n=8, size=16, lo=8, hi=12):
    """A bright square sliding from the left edge to the right across each demo (its progress is the position)."""
    lengths = rng.integers(lo, hi + 1, n)
    v = rng.integers(0, 30, (n, hi, size, size, 3)).astype(np.uint8)
    for e, t_end in enumerate(lengths):
        row = rng.integers(0, size - 4)
        for t in range(t_end):
            x = round(t * (size - 4) / (t_end - 1))
            v[e, t, row:row + 4, x:x + 4] = 220
        v[e, t_end:] = 0
    return v, lengths.astype(np.int32)


def test_vip_loss_matches_a_hand_computation():
    # 1-d embeddings, goal at 0: d_start = (2, 1), d_t = (1, 1), d_next = (0, 0.5); gamma 0.5
    s, g, t, nx = (jnp.array(v, jnp.float32)[:, None] for v in ([2, 1], [0, 0], [1, 1], [0, 0.5]))
    loss, parts = vip_loss(s, g, t, nx, gamma=0.5)
    # (1 - 0.5) * 1.5 + log(mean(exp(1 + 0.5 * 0 - 1), exp(1 + 0.5 * 0.5 - 1)))
    want = 0.75 + math.log((1 + math.exp(0.25)) / 2)
    assert float(loss) == pytest.approx(want, rel=1e-6) and float(parts["value"]) == pytest.approx(0.75)
    # l1 and l2 of 1-d embeddings: both the mean |value| over the 8 rows, 5.5 / 8
    loss_reg, _ = vip_loss(s, g, t, nx, gamma=0.5, l1=0.1, l2=0.1)
    assert float(loss_reg) == pytest.approx(want + 2 * 0.1 * 5.5 / 8, rel=1e-6)


def test_segments_stay_inside_their_demo():
    lengths = jnp.array([2, 5, 9], jnp.int32)
    (s, g, t, t1), ep = sample_segments(jax.random.PRNGKey(0), lengths, 4096, first_last=0.2)
    n = np.asarray(lengths)[np.asarray(ep)]
    s, g, t, t1 = map(np.asarray, (s, g, t, t1))
    assert np.all((0 <= s) & (s < g) & (g <= n - 1)) and np.all((s <= t) & (t < g)) and np.all(t1 == t + 1)
    assert set(np.unique(ep).tolist()) == {0, 1, 2}
    whole = (s == 0) & (g == n - 1)
    # 20 % forced, plus the draws that happen to span their demo: P(s = 0) P(k = T-1 | s = 0) = 1 / (T-1)^2
    natural = np.mean([1 / (t - 1) ** 2 for t in (2, 5, 9)])
    assert whole.mean() == pytest.approx(0.2 + 0.8 * natural, abs=0.03)
    (s, g, _, _), ep = sample_segments(jax.random.PRNGKey(1), lengths, 256, first_last=1.0)
    assert np.all(np.asarray(s) == 0) and np.all(np.asarray(g) == np.asarray(lengths)[np.asarray(ep)] - 1)


@pytest.fixture(scope="module")
def trained():
    videos, lengths = _videos(np.random.default_rng(0))
    return train_vip(videos, lengths, TINY, jax.random.PRNGKey(0)), videos, lengths


def test_vip_learns_progress_on_held_out_demos(trained):
    enc, videos, lengths = trained
    r = enc.report
    assert r["train_demos"] == 6 and r["heldout_demos"] == 2 and r["frames"] == int(lengths.sum())
    first, last = np.mean([c["loss"] for c in r["curve"][:2]]), np.mean([c["loss"] for c in r["curve"][-2:]])
    assert last < first - 0.1, r["curve"]
    # on demos it never trained on, the distance to their own last frame falls as the square nears it
    assert r["heldout"]["spearman_d_vs_time_to_go"] > 0.8, r["heldout"]
    # the score of the goal embedding is 1; the held-out demos' first frames score far below their last
    assert float(vip_score(enc, jnp.asarray(enc.goal))) == pytest.approx(1.0)
    held = range(6, 8)
    s_first = [float(vip_score(enc, enc.embed(videos[e, 0]))) for e in held]
    s_last = [float(vip_score(enc, enc.embed(videos[e, lengths[e] - 1]))) for e in held]
    assert min(s_last) > max(s_first) + 0.2, (s_first, s_last)


def test_save_load_and_terminal_reward(trained, tmp_path):
    enc = trained[0]
    frames = jnp.asarray(trained[1][6, :3])
    enc.save(tmp_path / "vip")
    back = VIPEncoder.load(tmp_path / "vip")
    np.testing.assert_array_equal(np.asarray(back.embed(frames)), np.asarray(enc.embed(frames)))
    assert back.d_start == enc.d_start and back.config == enc.config
    # r_T: the last valid window frame's score; 0 after an abort or with a frame missing
    reward = vip_terminal_reward(back)
    obs = [{"image": f} for f in frames]
    rec = jnp.stack([reward.frame(o) for o in obs])
    valid = jnp.ones(3, bool)
    want = float(vip_score(enc, enc.embed(frames[2])))
    assert float(reward.window(rec, valid, jnp.int32(TerminationCause.SUCCESS))) == pytest.approx(want, abs=1e-6)
    assert float(reward.window(rec, valid, jnp.int32(TerminationCause.ABORT_FORCE))) == 0.0
    assert float(reward.window(rec, valid.at[2].set(False), jnp.int32(TerminationCause.TIMEOUT))) == 0.0
    blob = (tmp_path / "vip" / "vip.safetensors").read_bytes()
    (tmp_path / "vip" / "vip.safetensors").write_bytes(blob[:-4] + b"\0\0\0\0")
    with pytest.raises(ValueError, match="SHA-256"):
        VIPEncoder.load(tmp_path / "vip")
    with pytest.raises(FileNotFoundError, match="train-vip"):
        VIPEncoder.load(tmp_path / "nothing")
    with pytest.raises(ValueError, match="gamma"):
        VIPConfig(gamma=1.0)


def test_train_vip_command_on_a_demo_dataset(tmp_path, capsys):
    rng = np.random.default_rng(1)
    videos, lengths = _videos(rng, n=5, size=32, lo=6, hi=8)
    with DatasetWriter(tmp_path / "ds", fps=5, image_size=32) as w:
        for e, t in enumerate(lengths):
            ok = e != 4  # the last demo failed: VIP never sees it
            w.add_episode(EpisodeRecord(frames=videos[e, :t], state=np.zeros((t, 20), np.float32),
                                        action=np.zeros((t, 7), np.float32), task="put the green cube into the "
                                        "container", session=0, success=ok, cause="success" if ok else "timeout"))
    argv = ["train-vip", "--data", str(tmp_path / "ds"), "--out", str(tmp_path / "vip"), "--steps", "4",
            "--batch", "4", "--image-size", "16", "--stride", "2"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["successful_demos"] == 4 and summary["steps"] == 4
    # every 2nd frame plus the last of each successful demo
    assert summary["frames"] == sum(len(set(range(0, t, 2)) | {t - 1}) for t in lengths[:4])
    enc = VIPEncoder.load(tmp_path / "vip")
    assert enc.report["source_frame_size"] == 32 and enc.config.image_size == 16
    assert json.loads((tmp_path / "vip" / "command.json").read_text())["exit_status"] == 0
    assert main(["train-vip", "--data", str(tmp_path / "nods"), "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.startswith("error: ")
    assert main([*argv[:5], "--stride", "0"]) == 2
    assert main(["train", "--reward", "vip", "--out", str(tmp_path / "r")]) == 2
    assert "--reward vip needs --vip" in capsys.readouterr().err
