"""The linear probes score what the features hold and nothing else: a feature that carries the label is read, the
shuffled-label control and features without it sit at chance."""

from __future__ import annotations

import numpy as np
import pytest

from irr_jax.benchmarks.backbone_probes import fit_probe, pixel_features, probe_encoders, probe_targets


def _labels(rng, n):
    inside = rng.random(n) < 0.3
    pos = rng.uniform(-0.3, 0.3, (n, 3))
    visible = rng.random(n) < 0.9
    return {"cube_pos": pos, "cube_in_container": inside, "gripper_width": rng.uniform(0, 0.05, n),
            "cube_visible": visible}


def test_probes_read_what_the_features_carry_and_the_controls_do_not():
    rng = np.random.default_rng(0)
    lab_tr, lab_te = _labels(rng, 600), _labels(rng, 300)

    def feats(lab, informative):
        noise = rng.normal(size=(len(lab["cube_in_container"]), 40))
        if informative:  # a linear code of the scene, hidden among noise dimensions
            noise[:, :3] += lab["cube_pos"] * 100
            noise[:, 3] += lab["cube_in_container"] * 4.0
            noise[:, 4] += lab["gripper_width"] * 1000
        return noise

    good = probe_targets(feats(lab_tr, True), lab_tr, feats(lab_te, True), lab_te)
    assert good["cube_in_container"]["auc"] > 0.9 and good["cube_in_container"]["auc95"][0] > 0.8
    assert good["cube_position"]["median_error_cm"] < 5 and min(good["cube_position"]["r2_xyz"]) > 0.8
    assert good["gripper_width"]["r2"] > 0.8
    blind = probe_targets(feats(lab_tr, False), lab_tr, feats(lab_te, False), lab_te)
    assert abs(blind["cube_in_container"]["auc"] - 0.5) < 0.12 and blind["gripper_width"]["r2"] < 0.1
    shuffled = probe_targets(feats(lab_tr, True), lab_tr, feats(lab_te, True), lab_te, shuffle=True)
    assert abs(shuffled["cube_in_container"]["auc"] - 0.5) < 0.12 and shuffled["gripper_width"]["r2"] < 0.1


def test_fit_probe_picks_a_penalty_and_handles_wide_features():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(100, 500))  # more features than rows: the dual solve
    y = x[:, :1] * 2.0
    pred, lam = fit_probe(x[:80], y[:80], x[80:])
    assert pred.shape == (20, 1) and lam > 0


def test_the_pixel_control_reads_an_object_the_pixels_show():
    """The control without an encoder is a working instrument: a bright square drawn where the labels say is found
    by the linear readout of the pixels; with the square left out of the images it is not."""
    rng = np.random.default_rng(2)

    def scenes(n, draw):
        lab = _labels(rng, n)
        lab["cube_visible"][:] = True
        img = rng.integers(0, 40, (n, 48, 48, 3), dtype=np.uint8)
        rows = ((lab["cube_pos"][:, 0] + 0.3) / 0.6 * 40).astype(int)
        cols = ((lab["cube_pos"][:, 1] + 0.3) / 0.6 * 40).astype(int)
        for i in range(n):
            if draw:
                img[i, rows[i]:rows[i] + 8, cols[i]:cols[i] + 8, 1] = 250
        return {"third_person": img, **lab}

    train, test = scenes(500, True), scenes(250, True)
    seen = probe_encoders({"raw_pixels": pixel_features}, train, test, cameras=("third_person",), controls=False)
    r2 = seen["raw_pixels"]["third_person"]["cube_position"]["r2_xyz"]
    assert min(r2[:2]) > 0.6  # the square's row and column
    empty = probe_encoders({"raw_pixels": pixel_features}, scenes(500, False), scenes(250, False),
                           cameras=("third_person",), controls=False)
    assert max(empty["raw_pixels"]["third_person"]["cube_position"]["r2_xyz"][:2]) < 0.2
    assert pixel_features(train["third_person"][:3]).shape == (3, 24 * 24 * 3)
    with pytest.raises(ValueError, match="multiple of 24"):
        pixel_features(np.zeros((1, 50, 50, 3), np.uint8))
