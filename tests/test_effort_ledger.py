"""The human-effort ledger counts from the runs' own artifacts and prices them at the stated rates."""

from __future__ import annotations

import json

import pytest

from irr_jax.experiments.effort_ledger import OperatorSeconds, base_effort, ledger, ledger_markdown


def _run(name, reward, episodes, checkpoint, labels=0, final=30, base=20):
    rows = [{"env_steps": 0, "layouts": "validation", "causes": {"success": 20, "timeout": 30}, "success": 0.4}]
    rows += [{"env_steps": 100 * (i + 1), "wall_s": float(i), "episodes": e} for i, e in enumerate(episodes)]
    rows += [{"env_steps": 500, "layouts": "validation", "causes": {"success": 25, "timeout": 25}, "success": 0.5}]
    summary = {"reward": reward, "seed": 0, "base_policy": {"checkpoint": str(checkpoint)},
               "preparation": {"kind": "bank", "labels": labels} if reward != "oracle" else {"kind": "labels"},
               "final_eval": {"successes": final, "episodes": 50, "success_rate": final / 50},
               "base_eval": {"successes": base, "episodes": 50, "success_rate": base / 50}}
    return name, rows, summary


def test_the_ledger_counts_what_each_condition_needed(tmp_path):
    pol = tmp_path / "pi0"
    pol.mkdir()
    (pol / "policy.json").write_text(json.dumps({"weights_sha256": "x", "human_effort": {
        "demonstrations": 245, "demo_mean_s": 30.0, "relabelled_states": 0, "relabel_rollouts": 0}}))
    runs = [_run("oracle", "oracle", [10, 15], pol), _run("irr", "irr-decision", [12, 13], pol),
            _run("calibrated", "irr-calibrated", [11, 9], pol, labels=100, final=20)]
    t = ledger(runs, OperatorSeconds(per_outcome_label=3.0, per_reset=10.0, per_audit=2.0))
    base, oracle, irr, cal = t["rows"]
    assert base["kind"] == "base" and base["counts"]["demonstrations"] == 245
    assert base["seconds"]["total"] == pytest.approx(245 * 30.0)  # the demos' own mean duration
    assert oracle["counts"]["outcome_labels"] == 25 and irr["counts"]["outcome_labels"] == 0
    assert cal["counts"]["calibration_labels"] == 100 and irr["counts"]["calibration_labels"] == 0
    assert oracle["counts"]["audits"] == 100 and oracle["counts"]["resets"] == 25 + 100  # two validation passes
    assert oracle["seconds"]["outcome_labels"] == pytest.approx(75.0)
    assert irr["seconds"]["total"] == pytest.approx(245 * 30 + 2 * 100 + 10 * 125)
    assert irr["person_s_per_point_gained"] == pytest.approx((2 * 100 + 10 * 125) / 20)
    assert "person_s_per_point_gained" not in cal  # no gain over the base: no cost per point
    # the rates are the assumptions: doubling the label rate doubles the oracle's label seconds only
    t2 = ledger(runs, OperatorSeconds(per_outcome_label=6.0, per_reset=10.0, per_audit=2.0, per_demonstration=28.0))
    assert t2["rows"][1]["seconds"]["outcome_labels"] == pytest.approx(150.0)
    assert t2["rows"][2]["seconds"]["total"] == pytest.approx(245 * 28 + 2 * 100 + 10 * 125)
    md = "\n".join(ledger_markdown(t))
    assert "| oracle (seed 0) | 245 |" in md and "an outcome label 3 s" in md
    with pytest.raises(ValueError, match="per_reset"):
        OperatorSeconds(per_reset=-1.0).validate()


def test_the_shipped_bases_effort_comes_from_their_files():
    dagger = base_effort("assets/policies/visual_pi0_dagger")
    assert dagger["relabelled_states"] == 104202 and dagger["demonstrations"] == 245
    assert base_effort("assets/policies/visual_pi0")["relabelled_states"] == 0
    assert base_effort(None) is None and base_effort("no/such/policy") is None
