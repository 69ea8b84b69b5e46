"""The linear probes score what the features hold and nothing else: a feature that carries the label is read, the
shuffled-label control and features without it sit at chance."""

from __future__ import annotations

import numpy as np

from irr_jax.benchmarks.backbone_probes import fit_probe, probe_targets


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
