"""RQ1's controls: the object taken out of a success (absent) or moved onto the table (elsewhere), paired layout by
layout with the correct windows they are made from; and the paired difference every detector is judged by."""

from __future__ import annotations

import numpy as np
import pytest

from irr_jax.benchmarks.nearmiss import NearMissConfig, generate, read_dataset, write_dataset
from irr_jax.benchmarks.sanity import HIDDEN_Z, paired_differences
from irr_jax.envs import TerminationCause
from irr_jax.envs.config import TABLE_HEIGHT
from irr_jax.envs.termination import CUBE_HALF

# the config of tests/test_object_control.py: one compiled rollout and render serve both (the persistent XLA cache)
CFG = NearMissConfig(per_category=3, categories=("correct", "absent", "elsewhere"), camera="wrist", batch=9)


@pytest.fixture(scope="module")
def windows():
    return generate(CFG)


def test_controls_are_the_correct_windows_with_the_cube_moved(windows):
    c, a, e = windows["correct"], windows["absent"], windows["elsewhere"]
    assert c["success"].all()  # the expert's placements: every one a verified success
    for w in (a, e):
        np.testing.assert_array_equal(w["pair_index"], np.arange(3))
        np.testing.assert_array_equal(w["proprio"], c["proprio"])  # the arm exactly where it was
        np.testing.assert_array_equal(w["layouts"], c["layouts"])
        assert not w["success"].any() and np.all(w["cause"] == TerminationCause.FAILURE)  # the simulator's verdict
    np.testing.assert_allclose(a["cube_height_m"], HIDDEN_Z - TABLE_HEIGHT - CUBE_HALF, atol=1e-5)
    assert np.all((e["cube_offset_m"] > 0.08) & (e["cube_offset_m"] <= CFG.elsewhere_distance_m[1] + 1e-6))
    np.testing.assert_allclose(e["cube_height_m"], 0.0, atol=1e-5)  # resting on the table
    # only the cube's pixels change: from the wrist, over the container, a few hundred of the 96 x 96 in every frame
    changed = (np.abs(c["images"].astype(int) - a["images"]).sum(-1) > 30).sum(axis=(2, 3))
    assert np.all(changed >= 100) and np.all(changed < 0.25 * 96 * 96), changed


def test_controls_write_and_read_back_with_their_pairs(windows, tmp_path):
    write_dataset(windows, CFG, tmp_path / "nm")
    back = read_dataset(tmp_path / "nm")
    assert list(back) == ["correct", "absent", "elsewhere"]
    np.testing.assert_array_equal(back["absent"]["pair_index"], windows["absent"]["pair_index"])
    assert "pair_index" not in back["correct"]
    np.testing.assert_array_equal(back["elsewhere"]["success"], windows["elsewhere"]["success"])


def test_a_sitting_renders_the_same_executions_in_that_sittings_scene(windows):
    import dataclasses

    sat = generate(dataclasses.replace(CFG, categories=("correct", "absent"), sitting=5))
    np.testing.assert_array_equal(sat["correct"]["success"], windows["correct"]["success"])
    np.testing.assert_allclose(sat["correct"]["proprio"], windows["correct"]["proprio"], atol=1e-6)
    assert np.abs(sat["correct"]["images"].astype(int) - windows["correct"]["images"]).mean() > 2.0


def test_paired_difference_fails_a_detector_blind_to_the_object(windows):
    n = 3
    windows = {"correct": {"success": np.ones(n, bool)}, "absent": {"pair_index": np.arange(n)}}
    seeing = paired_differences(windows, {"correct": np.array([0.9, 0.8, 0.85]), "absent": np.array([0.1, 0.2, 0.1])})
    assert seeing["absent"]["moves_with_object"] and seeing["absent"]["success_scores_higher"] == 1.0
    np.testing.assert_allclose(seeing["absent"]["median"], 0.75)  # 0.8, 0.6, 0.75
    blind = paired_differences(windows, {"correct": np.array([0.9, 0.5, 0.7]), "absent": np.array([0.88, 0.52, 0.69])},
                               {"correct": np.array([True, False, True]), "absent": np.array([True, False, True])})
    assert not blind["absent"]["moves_with_object"] and blind["absent"]["same_decision"] == 1.0


def test_controls_need_the_correct_windows_they_edit():
    with pytest.raises(ValueError, match="correct's windows edited"):
        NearMissConfig(categories=("absent",)).validate()
    with pytest.raises(ValueError, match="may not have more windows than 'correct'"):
        NearMissConfig(categories=("correct", "elsewhere"), sizes=(("elsewhere", 200),)).validate()
    with pytest.raises(ValueError, match="sitting must be -1"):
        NearMissConfig(sitting=-3).validate()
