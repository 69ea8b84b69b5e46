"""Eq. 2's bank from demonstration endpoints: one endpoint per successful bank-session demo, embedded by phi, tau
from the bank, eta positive-only from the held-out sessions (checked against a float64 NumPy recomputation), the
files round-trip, and bad inputs are refused with the reason."""

from __future__ import annotations

import functools
import math

import jax
import numpy as np
import pytest
from _tiny_visual import tiny_visual_policy

from irr_jax.data import DatasetError, EpisodeRecord
from irr_jax.data.memory import InMemoryDemos
from irr_jax.data.window_export import WindowDemos, export_windows, load_demos
from irr_jax.rewards import ReferenceBank
from irr_jax.rewards.demo_bank import DemoBankConfig, build_demo_bank, embed_images

M = 3


@functools.lru_cache(maxsize=1)
def _phi():  # one object: its jitted embedding compiles once per test session
    return tiny_visual_policy()


def _records(rng, sessions=3, per_session=8):
    """Successes end on a bright scene with a small random patch; failures on a dark one."""
    out = []
    for s in range(sessions):
        for i in range(per_session):
            t = 6
            success = i % 4 != 3
            frames = rng.integers(0, 40, (t, 56, 56, 3)).astype(np.uint8)
            if success:
                frames[-M:] += 150
            y, x = rng.integers(0, 48, 2)
            frames[-M:, y:y + 8, x:x + 8] = rng.integers(0, 255, 3).astype(np.uint8)
            window = np.zeros(t, bool)
            window[-M:] = True
            out.append(EpisodeRecord(frames=frames, state=np.zeros((t, 20), np.float32),
                                     action=np.zeros((t, 7), np.float32), task="put the green cube into the container",
                                     session=s, window_frame=window, success=success,
                                     cause="success" if success else "timeout"))
    return out


def _np_reward(zw: np.ndarray, bank: np.ndarray, k: int, tau: float) -> float:
    d = ((zw[:, None, :].astype(np.float64) - bank[None].astype(np.float64)) ** 2).sum(-1)
    return float(np.exp(-np.sort(d, axis=-1)[:, :k].mean(-1) / tau).min())


def test_bank_from_demo_endpoints_tau_and_positive_only_eta(tmp_path):
    rng = np.random.default_rng(0)
    records = _records(rng)
    demos = InMemoryDemos(records, fps=5)
    phi = _phi()
    cfg = DemoBankConfig(k=3, holdout_sessions=(2,), acceptance=0.8, batch=8, eta_leave_out="holdout")
    bank, report = build_demo_bank(demos, phi, cfg)
    bank_eps = [e for e, r in enumerate(records) if r.success and r.session != 2]
    assert bank.num_tasks == 1 and bank.size(0) == len(bank_eps) == 12
    assert bank.episode_ids[0] == tuple(str(e) for e in bank_eps)
    assert bank.spec == phi.embedding_spec("mean")
    # the endpoints are the last window frames, embedded by phi
    z_ends = embed_images(phi, np.stack([records[e].frames[-1] for e in bank_eps]), "mean", 5)
    np.testing.assert_allclose(bank.embeddings[0, :12], z_ends, atol=1e-5)
    # eta: the positive-only quantile of the held-out successes' eq. 5 rewards, recomputed in float64
    held = [e for e, r in enumerate(records) if r.session == 2]
    rewards = {e: _np_reward(embed_images(phi, records[e].frames[-M:], "mean", 8), z_ends, 3, bank.tau[0])
               for e in held}
    ok = np.sort([rewards[e] for e in held if records[e].success])[::-1]
    want_eta = ok[math.ceil(0.8 * len(ok)) - 1]
    assert bank.eta[0] == pytest.approx(want_eta, abs=1e-5)
    t = report["tasks"]["0"]
    assert t["eta_judged_on_its_own_sessions"]  # fitted on the held-out sessions, so not a test of them
    assert t["labels_used"] == 0 and t["heldout_successes"] == len(ok) == 6 and t["heldout_failures"] == 2
    assert t["heldout_failures_accepted"] == sum(rewards[e] >= bank.eta[0] for e in held if not records[e].success)
    # tau: the median distance to the 3 nearest endpoints of the *other* session, over ln 2 (float64)
    sess = np.array([records[e].session for e in bank_eps])
    d = ((z_ends[:, None].astype(np.float64) - z_ends[None]) ** 2).sum(-1)
    d[sess[:, None] == sess[None]] = np.inf
    assert bank.tau[0] == pytest.approx(np.median(np.sort(d, 1)[:, :3].mean(1)) / math.log(2), rel=1e-4)
    assert report["window_frames"] == M
    bank.save(tmp_path / "bank")
    again = ReferenceBank.load(tmp_path / "bank")
    assert again.eta == bank.eta and again.tau == bank.tau and again.spec == bank.spec


def test_positive_only_eta_from_the_banks_own_successes_each_without_its_endpoint():
    """eta_leave_out="episode": eta is the acceptance quantile of the bank demos' own window rewards, each scored
    against the bank with its own endpoint masked out (float64 recomputation); the bank itself is unchanged."""
    rng = np.random.default_rng(2)
    records = _records(rng)
    demos, phi = InMemoryDemos(records, fps=5), _phi()
    cfg = DemoBankConfig(k=3, holdout_sessions=(2,), acceptance=0.8, batch=8, eta_leave_out="episode")
    bank, report = build_demo_bank(demos, phi, cfg)
    base, _ = build_demo_bank(demos, phi, DemoBankConfig(k=3, holdout_sessions=(2,), acceptance=0.8, batch=8,
                                                         eta_leave_out="holdout"))
    np.testing.assert_array_equal(bank.embeddings, base.embeddings)
    assert bank.tau == base.tau and bank.eta != base.eta
    bank_eps = [e for e, r in enumerate(records) if r.success and r.session != 2]
    z_ends = embed_images(phi, np.stack([records[e].frames[-1] for e in bank_eps]), "mean", 5)
    own = []
    for i, e in enumerate(bank_eps):
        others = np.delete(z_ends, i, axis=0)
        own.append(_np_reward(embed_images(phi, records[e].frames[-M:], "mean", 8), others, 3, bank.tau[0]))
    own = np.sort(own)[::-1]
    assert bank.eta[0] == pytest.approx(own[math.ceil(0.8 * len(own)) - 1], abs=1e-5)
    t = report["tasks"]["0"]
    assert t["labels_used"] == 0 and "own endpoint" in t["eta_from"]
    assert t["bank_success_reward_median"] == pytest.approx(float(np.median(own)), abs=1e-5)
    with pytest.raises(ValueError, match="eta_leave_out"):
        DemoBankConfig(eta_leave_out="sessions").validate()


def test_default_eta_leaves_each_bank_session_out_and_never_sees_the_held_out_one():
    """The default eta (leave one session out): each bank demo's window scored against the bank without its own
    session's endpoints (float64 recomputation), the acceptance quantile of those; the held-out session is judged by
    it and cannot move it (its frames replaced, eta is unchanged and its sensitivity is not); a bank from one
    sitting is refused, naming what is left."""
    rng = np.random.default_rng(5)
    records = _records(rng, sessions=4)
    demos, phi = InMemoryDemos(records, fps=5), _phi()
    cfg = DemoBankConfig(k=3, holdout_sessions=(3,), acceptance=0.8, batch=8)
    assert cfg.eta_leave_out == "session"
    bank, report = build_demo_bank(demos, phi, cfg)
    bank_eps = [e for e, r in enumerate(records) if r.success and r.session != 3]
    sess = np.array([records[e].session for e in bank_eps])
    z_ends = embed_images(phi, np.stack([records[e].frames[-1] for e in bank_eps]), "mean", 5)
    cv = np.sort([_np_reward(embed_images(phi, records[e].frames[-M:], "mean", 8), z_ends[sess != records[e].session],
                             3, bank.tau[0]) for e in bank_eps])[::-1]
    assert bank.eta[0] == pytest.approx(cv[math.ceil(0.8 * len(cv)) - 1], abs=1e-5)
    t = report["tasks"]["0"]
    assert not t["eta_judged_on_its_own_sessions"] and t["labels_used"] == 0
    assert sorted(t["left_out_sessions"]) == ["0", "1", "2"]
    assert sum(v["successes"] for v in t["left_out_sessions"].values()) == len(bank_eps)
    # the held-out session: other frames, the same eta; what it is judged to accept follows its frames
    dark = [EpisodeRecord(**{**r.__dict__, "frames": (r.frames // 4).astype(np.uint8)}) if r.session == 3 else r
            for r in records]
    again, again_report = build_demo_bank(InMemoryDemos(dark, fps=5), phi, cfg)
    assert again.eta == bank.eta and again.tau == bank.tau
    assert again_report["tasks"]["0"]["heldout_success_reward_median"] != t["heldout_success_reward_median"]
    one = [r for r in records if r.session in (0, 3)]
    with pytest.raises(ValueError, match="needs two or more .*eta_leave_out='episode' is what is left"):
        build_demo_bank(InMemoryDemos(one, fps=5), phi, cfg)


def test_window_export_builds_the_same_bank_as_its_dataset(tmp_path):
    """irr-jax windows keeps each episode's window and row: the bank built from the export is the dataset's, bit
    for bit; a missing or foreign file and a request for a full episode are refused with the reason."""
    records = _records(np.random.default_rng(3))
    demos, phi = InMemoryDemos(records, fps=5), _phi()
    summary = export_windows(demos, tmp_path / "w")
    assert summary["episodes"] == len(records) and summary["window_frames"] == M
    assert summary["successes"] == sum(r.success for r in records)
    loaded = load_demos(tmp_path / "w")
    assert isinstance(loaded, WindowDemos) and loaded.fps == 5.0
    np.testing.assert_array_equal(loaded.window_frames(7), records[7].frames[-M:])
    cfg = DemoBankConfig(k=3, holdout_sessions=(2,), batch=8, eta_leave_out="episode")
    want, want_report = build_demo_bank(demos, phi, cfg)
    got, got_report = build_demo_bank(load_demos(tmp_path / "w.npz"), phi, cfg)
    np.testing.assert_array_equal(got.embeddings, want.embeddings)
    assert (got.tau, got.eta, got.episode_ids) == (want.tau, want.eta, want.episode_ids)
    assert got_report["tasks"] == want_report["tasks"]
    with pytest.raises(DatasetError, match="observation windows only"):
        loaded.episode(0)
    with pytest.raises(FileNotFoundError, match="irr-jax windows writes both"):
        WindowDemos(tmp_path / "nothing")
    (tmp_path / "x.json").write_text('{"format": "other"}')
    (tmp_path / "x.npz").write_bytes((tmp_path / "w.npz").read_bytes())
    with pytest.raises(DatasetError, match="format 'other'"):
        load_demos(tmp_path / "x")


def test_bank_refuses_what_it_cannot_build_from():
    rng = np.random.default_rng(1)
    records = _records(rng)
    phi = _phi()
    with pytest.raises(ValueError, match="no successful episode in the held-out sessions"):
        build_demo_bank(InMemoryDemos(records, fps=5), phi, DemoBankConfig(k=3, holdout_sessions=(7,)))
    with pytest.raises(ValueError, match="tau needs more than k=20"):
        build_demo_bank(InMemoryDemos(records, fps=5), phi, DemoBankConfig(k=20, holdout_sessions=(2,)))
    small = [r for r in records]
    small[0] = EpisodeRecord(**{**small[0].__dict__, "window_frame": np.zeros(6, bool)})
    with pytest.raises(ValueError, match="window lengths"):
        build_demo_bank(InMemoryDemos(small, fps=5), phi, DemoBankConfig(k=3, holdout_sessions=(2,)))
    with pytest.raises(ValueError, match="acceptance"):
        DemoBankConfig(acceptance=0.0).validate()


def test_learner_reward_selects_the_task_bank_and_decides_with_eta():
    """`irr_bank_reward` (the learner's IRR reward): the episode's task id picks its bank and tau inside the jitted
    window reward (checked against float64 NumPy), a task without references and an aborted attempt get 0,
    decision=True gives eq. 6's y-hat with the task's eta, and a bank of another encoder or pooling is refused."""
    from irr_jax.envs import TerminationCause
    from irr_jax.envs.config import NUM_TASK_IDS
    from irr_jax.rewards.terminal import irr_bank_reward

    rng = np.random.default_rng(3)
    phi = _phi()
    images = rng.integers(0, 255, (12, 56, 56, 3)).astype(np.uint8)
    z = embed_images(phi, images, "mean", 12)
    spec = phi.embedding_spec("mean")
    tasks = np.array([0] * 6 + [1] * 6)
    bank = ReferenceBank.from_endpoints(z, tasks, [str(i) for i in range(12)], ["0"] * 12, spec, 2)
    k = 2
    window = images[[0, 7, 8]]  # one frame among task 0's references, two among task 1's
    zw = z[[0, 7, 8]]

    def worst_d(g):  # the window's largest eq. 3 distance to task g's bank, float64
        d = ((zw[:, None].astype(np.float64) - z[tasks == g][None]) ** 2).sum(-1)
        return np.sort(d, axis=-1)[:, :k].mean(-1).max()

    bank = bank.with_tau([worst_d(0) / -math.log(0.6), worst_d(1) / -math.log(0.3)])  # scores near 0.6 and 0.3
    want = [_np_reward(zw, z[tasks == g], k, bank.tau[g]) for g in (0, 1)]
    assert abs(want[0] - want[1]) > 1e-3  # the banks tell the tasks apart
    reward = irr_bank_reward(phi, bank, k=k)
    frame = jax.jit(jax.vmap(reward.frame))
    win = jax.jit(reward.window)

    def r_T(task, cause=TerminationCause.SUCCESS, fn=win, rec_fn=frame):
        obs = {"image": window, "task": np.broadcast_to(np.eye(NUM_TASK_IDS)[task], (3, NUM_TASK_IDS))}
        return float(fn(rec_fn(obs), np.ones(3, bool), np.int32(cause)))

    for g in (0, 1):
        assert r_T(g) == pytest.approx(want[g], rel=1e-4, abs=1e-6)
    assert r_T(2) == 0.0  # no bank for this task
    assert r_T(0, TerminationCause.ABORT_FORCE) == 0.0
    eta = (want[0] + want[1]) / 2  # between the two tasks' scores
    decided = irr_bank_reward(phi, bank.with_eta([eta, eta]), k=k, decision=True)
    for g in (0, 1):
        assert r_T(g, fn=jax.jit(decided.window)) == float(want[g] >= eta)
    assert decided.name == "irr_decision" and decided.eta == pytest.approx(eta)
    with pytest.raises(ValueError, match="eta per task"):
        irr_bank_reward(phi, bank, k=k, decision=True)
    with pytest.raises(ValueError, match="pooling"):
        irr_bank_reward(phi, bank, k=k, pooling="cls")
    # a wrist bank beside a rendering env: the reward reads obs["wrist_image"], never the third-person image
    beside = irr_bank_reward(phi, bank, k=k, image_key="wrist_image")
    obs = {"image": np.zeros_like(window), "wrist_image": window,
           "task": np.broadcast_to(np.eye(NUM_TASK_IDS)[0], (3, NUM_TASK_IDS))}
    np.testing.assert_allclose(np.asarray(jax.vmap(beside.frame)(obs)["z"]), zw, atol=1e-5)
    assert r_T(0, fn=jax.jit(beside.window), rec_fn=lambda o: jax.vmap(beside.frame)(
        {**o, "image": np.zeros_like(window), "wrist_image": o["image"]})) == pytest.approx(want[0], rel=1e-4)
    with pytest.raises(ValueError, match="image_key must be 'image' or 'wrist_image'"):
        irr_bank_reward(phi, bank, k=k, image_key="depth")


def test_two_demo_sources_make_one_bank_with_each_tasks_endpoints():
    """`irr-jax bank --data A --data B`: task 0's demos and task 1's pooled; every task gets its own endpoints,
    tau and eta, and a window is read from the source that holds it."""
    import dataclasses

    from irr_jax.data.concat import ConcatDemos

    a = _records(np.random.default_rng(10), sessions=3, per_session=8)
    b = [dataclasses.replace(r, env_task_id=1) for r in _records(np.random.default_rng(11), sessions=3, per_session=4)]
    demos = ConcatDemos([InMemoryDemos(a, fps=5), InMemoryDemos(b, fps=5)])
    assert [r["episode_index"] for r in demos.episodes] == list(range(len(a) + len(b)))
    assert demos.episodes[len(a)]["source_episode_index"] == 0
    np.testing.assert_array_equal(demos.window_frames(len(a) + 2), b[2].frames[-M:])
    with pytest.raises(KeyError, match="no episode 99"):
        demos.window_frames(99)
    bank, report = build_demo_bank(demos, _phi(), DemoBankConfig(k=2, holdout_sessions=(2,), batch=8))
    assert bank.num_tasks == 2
    assert bank.size(0) == sum(r.success and r.session != 2 for r in a) == 12
    assert bank.size(1) == sum(r.success and r.session != 2 for r in b) == 6
    assert set(report["tasks"]) == {"0", "1"} and all(report["tasks"][t]["eta"] is not None for t in ("0", "1"))


def test_a_few_new_demos_select_across_sessions_and_keep_the_held_out_one():
    """SelectDemos (a new task's bank from N demos): N counted outside the held-out sessions, taken in turn from
    each session when interleaved, the held-out session kept besides; nothing else can be read through it."""
    from irr_jax.data.concat import SelectDemos

    recs = _records(np.random.default_rng(12), sessions=3, per_session=4)
    src = InMemoryDemos(recs, fps=5)
    few = SelectDemos(src, first=3, also_sessions=(2,), interleave=True)
    counted = [r for r in few.episodes if r["session"] != 2]
    assert [r["session"] for r in counted] == [0, 1, 0]  # in turn: session 0's first, session 1's first, ...
    assert sum(r["session"] == 2 for r in few.episodes) == 4  # the held-out session whole, not counted
    first = SelectDemos(src, first=3)
    assert [r["episode_index"] for r in first.episodes] == [0, 1, 2]
    np.testing.assert_array_equal(first.window_frames(1), recs[1].frames[-M:])
    with pytest.raises(KeyError, match="not among the selected"):
        first.window_frames(5)
    with pytest.raises(ValueError, match="first 9 episodes outside sessions"):
        SelectDemos(src, first=9, also_sessions=(2,))
