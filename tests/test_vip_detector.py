"""VIP as a near-miss detector: it scores each window's last frame as the learner's r_T does, its positive-only eta
comes from the demos' successful endpoints alone, and the per-category FPR and sensitivity count what it accepts."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from irr_jax.benchmarks.vip_detector import last_frame_scores, positive_only_eta, score_vip
from irr_jax.external import VIPConfig, VIPEncoder
from irr_jax.external.vip import _init

TINY = VIPConfig(image_size=16, channels=(8, 8), dim=8, batch_size=16, steps=1)


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(0)
    goal_img, start_img = (rng.integers(0, 255, (16, 16, 3)).astype(np.uint8) for _ in range(2))
    params = _init(TINY, jax.random.PRNGKey(0))
    probe = VIPEncoder(TINY, params, np.zeros(TINY.dim, np.float32), 1.0, {})
    g, s = np.asarray(probe.embed(np.stack([goal_img, start_img])))
    # the goal is the goal image's embedding and d_start its distance to the start image: scores 1 and 0 exactly
    vip = VIPEncoder(TINY, params, g, float(np.linalg.norm(s - g)), {})
    return vip, goal_img, start_img


class _Demos:
    root = "demos"

    def __init__(self, frames, success):
        self.frames = frames
        self.episodes = [{"episode_index": i, "success": bool(v)} for i, v in enumerate(success)]

    def window_frames(self, i):
        return self.frames[i]


def test_it_scores_the_last_frame_and_counts_accepted_failures(scene):
    vip, goal, start = scene
    # correct placements end at the goal but begin at the start frame: only the last frame counts
    correct = np.stack([np.stack([start, start, goal])] * 4)
    beside = np.stack([np.stack([goal, goal, start])] * 5)
    beside[0, -1] = goal  # one near miss that looks like the goal: VIP accepts it, a false positive
    np.testing.assert_allclose(last_frame_scores(vip, correct), 1.0, atol=1e-5)
    windows = {"correct": {"images": correct, "success": np.ones(4, bool)},
               "beside": {"images": beside, "success": np.zeros(5, bool)}}
    demos = _Demos(np.stack([np.stack([start, goal])] * 3 + [np.stack([goal, start])]), [1, 1, 1, 0])
    eta = positive_only_eta(vip, demos, acceptance=0.9)
    # the failed demo (ending at the start image) is not among the endpoints the rule reads
    assert eta["endpoints"] == 3 and eta["labels_used"] == 0 and eta["eta"] == pytest.approx(1.0, abs=1e-5)
    out = score_vip(windows, vip, eta["eta"] - 1e-3)
    assert out["categories"]["correct"]["sensitivity"] == 1.0 and out["categories"]["correct"]["fpr"] is None
    b = out["categories"]["beside"]
    assert b["accepted"] == 1 and b["fpr"] == pytest.approx(0.2) and b["sensitivity"] is None
    assert out["fpr"] == pytest.approx(0.2) and out["auc"] == pytest.approx(1 - 0.5 * 1 / 5)  # one tie of 20
    assert out["auc_by_task"] == {0: pytest.approx(0.9)}  # windows without a task id are task 0's


def test_bad_inputs_are_named(scene):
    vip = scene[0]
    with pytest.raises(ValueError, match="acceptance must be in"):
        positive_only_eta(vip, _Demos(np.zeros((1, 2, 16, 16, 3), np.uint8), [1]), acceptance=0.0)
    with pytest.raises(ValueError, match="no successful demo"):
        positive_only_eta(vip, _Demos(np.zeros((1, 2, 16, 16, 3), np.uint8), [0]))
    with pytest.raises(ValueError, match=r"expected \[n, m, H, W, 3\]"):
        last_frame_scores(vip, np.zeros((2, 16, 16), np.uint8))
