"""The layout-difficulty report: it tells a hard layout set from an unlucky seed, on outcome matrices whose cause
is planted, and its statistics agree with brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from irr_jax.benchmarks.layout_difficulty import (
    difficulty_report,
    fit_logistic,
    layout_features,
    poisson_binomial_cdf,
)


def _layouts(rng, n, low, high):
    a = np.zeros((n, 10), np.float32)
    a[:, 0] = rng.uniform(low, high, n)  # the cube's distance along x: the planted difficulty
    a[:, 1] = rng.uniform(-0.2, 0.2, n)
    a[:, 3], a[:, 4] = 0.4, rng.uniform(-0.2, 0.2, n)
    return a


def _runs(rng, layouts, p_of, seeds=3):
    p = p_of(layouts)
    return {"seeds": list(range(seeds)),
            "outcomes": ["".join("1" if v else "0" for v in rng.random(len(p)) < p) for _ in range(seeds)]}


def test_poisson_binomial_matches_brute_force():
    p = np.array([0.1, 0.5, 0.8, 0.3])
    for k in range(5):
        brute = sum(np.prod([q if b else 1 - q for q, b in zip(p, bits, strict=True)])
                    for bits in itertools.product([0, 1], repeat=4) if sum(bits) <= k)
        assert poisson_binomial_cdf(p, k) == pytest.approx(brute)


def test_logistic_fit_finds_the_planted_feature():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4000, 3))
    y = rng.random(4000) < 1 / (1 + np.exp(-(0.3 - 2.0 * x[:, 1])))
    w = fit_logistic(x, y)
    assert w[2] == pytest.approx(-2.0, abs=0.2) and abs(w[1]) < 0.15 and abs(w[3]) < 0.15


def test_a_hard_layout_set_is_told_from_a_bad_seed():
    rng = np.random.default_rng(1)
    p_of = lambda a: np.clip(1.2 - 1.5 * a[:, 0], 0, 1)  # far cubes are hard
    hard, easy1, easy2 = _layouts(rng, 50, 0.5, 0.6), _layouts(rng, 200, 0.3, 0.6), _layouts(rng, 100, 0.3, 0.6)
    runs = {"evaluation": _runs(rng, hard, p_of), "evaluation200": _runs(rng, easy1, p_of),
            "validation100": _runs(rng, easy2, p_of)}
    layouts = {"evaluation": hard, "evaluation200": easy1, "validation100": easy2}
    r = difficulty_report(runs, layouts)
    assert r["layouts"]["p_draw_at_most_reference"] < 0.01  # the reference set is a hard draw of layouts
    assert r["seed"]["p_at_most_reported"] > 0.05  # and its seed 0 is not unusual among its seeds
    g = r["geometry"]
    assert g["standardized_weights"]["cube_reach_m"] < 0  # the planted cause, found
    assert abs(g["reference_predicted_success"] - g["reference_observed_success"]) < 0.1
    # the control: the same layouts with difficulty removed, nothing to explain
    flat = {s: _runs(rng, layouts[s], lambda a: np.full(len(a), 0.5)) for s in layouts}
    assert difficulty_report(flat, layouts)["layouts"]["p_draw_at_most_reference"] > 0.01
    # a deterministic policy's seeds all agree: said so
    same = {s: {"seeds": [0, 1], "outcomes": [v["outcomes"][0]] * 2} for s, v in runs.items()}
    assert difficulty_report(same, layouts)["splits"]["evaluation"]["seeds_identical"]
    with pytest.raises(ValueError, match="reference split"):
        difficulty_report(runs, layouts, reference="validation")
    with pytest.raises(ValueError, match="outcomes per seed"):
        difficulty_report(runs, {**layouts, "evaluation": hard[:10]})


def test_layout_features_are_geometry():
    a = np.zeros((1, 10))
    a[0, :6] = [0.3, 0.4, -0.5, 0.3, 0.0, 0.0]
    np.testing.assert_allclose(layout_features(a)[0], [0.5, 0.4, 0.5, 0.3, 0.4])
    with pytest.raises(ValueError, match="layouts must be"):
        layout_features(np.zeros((3, 2)))


def test_start_sensitivity_pairs_the_same_layouts():
    from irr_jax.benchmarks.layout_difficulty import start_sensitivity

    fixed = {"evaluation": {"seeds": [0], "outcomes": ["110011"]}}
    perturbed = {"evaluation": {"seeds": [1, 2], "outcomes": ["100011", "110011"]}}
    r = start_sensitivity(fixed, perturbed)["evaluation"]
    assert r["fixed_successes"] == 4 and r["perturbed_mean_successes"] == 3.5
    assert [(x["flipped"], x["worsened"], x["improved"]) for x in r["perturbed"]] == [(1, 1, 0), (0, 0, 0)]
    with pytest.raises(ValueError, match="perturbed"):
        start_sensitivity(fixed, {"evaluation": {"seeds": [1], "outcomes": ["10"]}})


def test_outcome_runs_keeps_what_was_measured_and_the_record_reads_back():
    from irr_jax.benchmarks.layout_difficulty import outcome_runs, runs_from_record

    record = {"evaluation": {"2": {"outcomes": "01", "causes": {}}, "0": {"outcomes": "11", "causes": {}}}}
    # every (split, seed) is there: nothing is evaluated (no policy or env is touched)
    assert outcome_runs(None, None, ["evaluation"], [0, 2], done=record) is record
    assert runs_from_record(record)["evaluation"]["seeds"] == [0, 2]
    assert runs_from_record(record, seeds=[2])["evaluation"]["outcomes"] == ["01"]
