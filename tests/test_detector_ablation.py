"""The seed's detector ablations (`irr-jax ablation`): each variant changes one thing of the default recipe, is
scored by the learner's own reward and judged at one operating point, the eta accepting 90 % of the held-out
sitting's successes; the threshold row's rules are judged on the windows they did not see; the views' fusion accepts
only what both views accept. Synthetic windows and the tiny phi: the machinery, not the numbers."""

from __future__ import annotations

import sys

import numpy as np
import pytest

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_demo_bank import _phi, _records  # noqa: E402  (a tiny phi and synthetic demos with sessions)

from irr_jax.benchmarks.detector_ablation import HELDOUT, AblationConfig, detector_ablation, variants  # noqa: E402
from irr_jax.data.memory import InMemoryDemos  # noqa: E402
from irr_jax.envs import TerminationCause  # noqa: E402


def _windows(rng, n=8):
    """correct: bright windows with a patch (like the demos' successes); beside: dark; absent: correct's, dark."""
    def win(bright):
        f = rng.integers(0, 40, (n, 3, 56, 56, 3)).astype(np.uint8)
        if bright:
            f += 150
        return f

    def cat(images, success, **extra):
        return {"images": images, "success": np.full(n, success), "task_id": np.zeros(n, int),
                "cause": np.full(n, int(TerminationCause.SUCCESS if success else TerminationCause.FAILURE)),
                "proprio": np.zeros((n, 3, 20), np.float32), **extra}

    return {"correct": cat(win(True), True), "beside": cat(win(False), False),
            "absent": cat(win(False), False, pair_index=np.arange(n))}


@pytest.fixture(scope="module")
def result():
    rng = np.random.default_rng(0)
    demos = InMemoryDemos(_records(rng, sessions=5, per_session=8), fps=5)
    views = {"wrist": _windows(rng), "third_person": _windows(rng)}
    cfg = AblationConfig(pooling="mean", k=3, proprio_gate=(), stillness=False)
    return detector_ablation(views, {"wrist": demos, "third_person": demos}, _phi(), cfg), cfg


def test_every_row_of_the_seed_is_there_around_the_default(result):
    out, cfg = result
    rows = [v["row"] for v in out["variants"]]
    assert rows[0] == "default" and {"reference", "features", "persistence", "threshold", "views"} <= set(rows)
    names = [v.name for v in variants(cfg, ("wrist", "third_person"))]
    assert [v["name"] for v in out["variants"]][:len(names)] == names
    assert out["variants"][-1]["name"] == "both views (each must accept)"


def test_the_operating_point_accepts_90_percent_of_the_held_out_sitting(result):
    out, _ = result
    for v in out["variants"]:
        held = v["categories"][HELDOUT]
        if v["eta_rule"] == "operating_point" and v["row"] != "views" or v["name"].endswith("view"):
            assert held["sensitivity"] >= 0.9, v["name"]
        assert v["categories"]["beside"]["failures"] > 0


def test_threshold_rules_are_judged_on_the_windows_they_did_not_fit(result):
    out, _ = result
    by_name = {v["name"]: v for v in out["variants"]}
    for rule in ("positive-only eta", "calibrated eta"):
        cats = by_name[rule]["categories"]
        assert cats["correct"]["successes"] == 4 and cats["beside"]["failures"] == 4  # every other window of 8
    assert by_name["default (wrist, mean, m=3, bank)"]["categories"]["correct"]["successes"] == 8


def test_fusion_accepts_only_what_both_views_accept(result):
    out, _ = result
    by_name = {v["name"]: v for v in out["variants"]}
    both, one, other = by_name["both views (each must accept)"], by_name["default (wrist, mean, m=3, bank)"], \
        by_name["third_person view"]
    for c in ("correct", "beside", "absent"):
        n_both = round(both["categories"][c]["accepted"])
        assert n_both <= min(one["categories"][c]["accepted"], other["categories"][c]["accepted"])


def test_the_default_camera_must_have_windows_and_demos():
    with pytest.raises(ValueError, match="the default recipe's camera 'wrist' needs its windows and demos"):
        detector_ablation({"third_person": {}}, {"third_person": None}, _phi(), AblationConfig())
    with pytest.raises(ValueError, match="sensitivity must be in"):
        AblationConfig(sensitivity=1.5).validate()
