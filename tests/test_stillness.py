"""The positive-only stillness gate: a window's motion is phi's largest frame-to-frame distance (hand-computed), the
limit is the successful bank windows' largest motion plus the margin, the bank files carry it, and the learner's
reward gives a window that changes while it is watched 0 where the plain bank gives eq. 5's score."""

from __future__ import annotations

import numpy as np
import pytest

from irr_jax.rewards import ReferenceBank
from irr_jax.rewards.stillness import fit_stillness, stillness_limits, window_motion


def test_motion_is_the_largest_step_between_consecutive_valid_frames():
    e = np.eye(3, dtype=np.float32)
    z = np.stack([e[[0, 0, 1]], e[[2, 2, 2]]])  # window 0 jumps on its last frame (distance sqrt 2); 1 is still
    np.testing.assert_allclose(window_motion(z, np.ones((2, 3), bool)), [np.sqrt(2), 0.0], rtol=1e-6)
    valid = np.array([[True, True, False], [True, True, True]])  # the jump's frame missing: nothing moved
    np.testing.assert_allclose(window_motion(z, valid), [0.0, 0.0])
    half = np.stack([e[[0, 1, 1]] * 0.5])  # the first step, half the length
    np.testing.assert_allclose(window_motion(half, np.ones((1, 3), bool)), [np.sqrt(0.5)], rtol=1e-6)
    assert float(window_motion(z[:, :1], np.ones((2, 1), bool))[0]) == 0.0  # m = 1: no step to take
    with pytest.raises(ValueError, match="valid"):
        window_motion(z, np.ones((2, 2), bool))


def test_limit_is_the_largest_success_motion_plus_the_margin():
    limits = fit_stillness([0.01, 0.02, 0.05], [0, 0, 1], 3, margin=0.005)
    assert limits[:2] == pytest.approx((0.025, 0.055)) and np.isnan(limits[2])
    assert np.asarray(stillness_limits(limits))[2] == -np.inf  # a task without references never passes
    with pytest.raises(ValueError, match="margin"):
        fit_stillness([0.01], [0], 1, margin=-0.1)
    with pytest.raises(ValueError, match="finite"):
        fit_stillness([np.nan], [0], 1)
    with pytest.raises(ValueError, match=r"\[n\] each"):
        fit_stillness([0.01, 0.02], [0], 1)


def test_bank_files_carry_the_limit(tmp_path):
    from irr_jax.encoders.embedding import EmbeddingSpec

    spec = EmbeddingSpec("toy", "0", "mean", "none", 8, 1e-6, 4)
    bank = ReferenceBank.from_endpoints(np.eye(4, dtype=np.float32), np.array([0, 0, 0, 1]), list("abcd"),
                                        ["0"] * 4, spec, 3).with_tau([0.1, 0.1, 0.1])
    bank.with_stillness((0.02, 0.03, float("nan"))).save(tmp_path / "b")
    back = ReferenceBank.load(tmp_path / "b").stillness
    assert back[:2] == pytest.approx((0.02, 0.03)) and np.isnan(back[2])
    bank.save(tmp_path / "plain")
    assert ReferenceBank.load(tmp_path / "plain").stillness is None
    with pytest.raises(ValueError, match="one stillness limit"):
        bank.with_stillness((0.02,))


def test_builder_fits_the_limit_and_the_learner_reward_zeroes_a_moving_window():
    import jax
    from test_demo_bank import _phi, _records

    from irr_jax.data.memory import InMemoryDemos
    from irr_jax.envs import TerminationCause
    from irr_jax.envs.config import NUM_TASK_IDS
    from irr_jax.rewards.demo_bank import DemoBankConfig, build_demo_bank
    from irr_jax.rewards.terminal import irr_bank_reward

    records = _records(np.random.default_rng(4))
    demos = InMemoryDemos(records, fps=5)
    base = DemoBankConfig(k=3, holdout_sessions=(2,), acceptance=0.8, batch=8)
    bank, report = build_demo_bank(demos, _phi(), DemoBankConfig(**{**base.__dict__, "stillness": True,
                                                                     "stillness_margin": 0.001}))
    plain, _ = build_demo_bank(demos, _phi(), base)
    phi = _phi()
    wins = [r.frames[r.window_frame] for r in records if r.success and r.session != 2]
    z = np.stack([np.asarray(phi.embed(w, "mean")) for w in wins])
    own = max(np.linalg.norm(np.diff(zi, axis=0), axis=-1).max() for zi in z)  # the bank windows' largest step
    assert bank.stillness[0] == pytest.approx(own + 0.001, rel=1e-5)
    assert report["stillness"]["bank_window_motion_quantiles"]["q100"] == pytest.approx(own, rel=1e-5)
    assert bank.tau == plain.tau

    still = records[0].frames[records[0].window_frame]  # a bank success: still by its own limit
    moving = still.copy()
    moving[-1] = records[1].frames[-1]  # its last frame another success's (the patch elsewhere): each frame looks
    #                                     like a success, and the window changes
    step = np.linalg.norm(np.diff(np.asarray(phi.embed(moving, "mean")), axis=0), axis=-1).max()
    assert step > bank.stillness[0]  # what the gate is for: more motion than any bank success's window
    task = np.broadcast_to(np.eye(NUM_TASK_IDS)[0], (3, NUM_TASK_IDS))
    ok = np.int32(TerminationCause.SUCCESS)

    def r_T(b, frames):
        reward = irr_bank_reward(phi, b, k=3)
        rec = jax.vmap(reward.frame)({"image": frames, "task": task, "proprio": np.zeros((3, 20), np.float32)})
        return float(reward.window(rec, np.ones(3, bool), ok))

    assert r_T(bank, still) == pytest.approx(r_T(plain, still)) and r_T(plain, still) > 0
    assert r_T(plain, moving) > 0 and r_T(bank, moving) == 0.0
    with pytest.raises(ValueError, match="stillness_margin"):
        DemoBankConfig(stillness_margin=-1.0).validate()
