"""The main job's detector sees the object: the shipped pi_0's phi, the bank the job builds (the wrist view's
endpoints, max pooling, eta by leaving one session out, both gates) and the learner's own reward, on windows rendered
with the cube in place and, layout by layout, with the cube taken out of the scene or moved onto the table.

A detector whose r_T does not move when the object is removed is no detector: this fails if r_T stops depending on
the cube (the third-person grid-4x4 bank the job used before moved by +0.006 where successes spread 0.064)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from irr_jax.benchmarks.nearmiss import NearMissConfig, generate, score_irr
from irr_jax.cli import main
from irr_jax.cli.run import BASES
from irr_jax.policies.visual import VisualPolicy, default_checkpoint
from irr_jax.rewards import ReferenceBank

MARGIN = 0.3  # r_T units: a success minus the same layout without its cube (measured median 0.571 on 100 layouts)


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    recipe = BASES["visual"]
    out = tmp_path_factory.mktemp("bank") / "bank"
    assert main(["bank", "--data", str(recipe.demos), "--policy", str(recipe.policy), *recipe.bank_flags,
                 "--proprio-gate", recipe.proprio_gate, "--out", str(out)]) == 0
    bank, report = ReferenceBank.load(out), json.loads(out.with_name("bank.report.json").read_text())
    windows = generate(NearMissConfig(per_category=3, categories=("correct", "absent", "elsewhere"), camera="wrist",
                                      batch=9))
    scores: dict = {}
    result = score_irr(windows, VisualPolicy.load(default_checkpoint()), {"job": bank}, k=5, scores_out=scores)
    return bank, report, windows, result, {c: s[0] for c, s in scores["job"].items()}


def test_the_reward_drops_on_every_layout_when_the_cube_is_not_there(scored):
    bank, report, windows, result, r = scored
    assert report["camera"].endswith("wrist") and bank.spec.pooling == "max"
    assert windows["correct"]["success"].all() and not windows["absent"]["success"].any()
    eta = bank.eta[0]
    for control in ("absent", "elsewhere"):
        pair = windows[control]["pair_index"]
        drop = r["correct"][pair] - r[control]
        assert np.all(drop > MARGIN), (control, drop)
        assert np.all(r["correct"] >= eta) and not np.any(r[control] >= eta)  # eq. 6: each success in, none out
        assert result["job_paired"][control]["moves_with_object"]


def test_the_jobs_eta_is_judged_on_a_sitting_it_was_not_fitted_on(scored):
    _, report, _, _, _ = scored
    t = report["tasks"]["0"]
    assert report["config"]["eta_leave_out"] == "session" and not t["eta_judged_on_its_own_sessions"]
    assert "4" not in t["left_out_sessions"] and report["config"]["holdout_sessions"] == [4]
    assert t["labels_used"] == 0
    assert t["heldout_successes_accepted"] >= 0.9 * t["heldout_successes"]  # the held-out sitting's successes
