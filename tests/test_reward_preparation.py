"""Each RQ2 reward's preparation (labels and compute before training) is read from the artifacts a run names and
lands in the report: the oracle's labels are its training episodes, a calibrated bank's are its labelled attempts."""

from __future__ import annotations

import json

from irr_jax.experiments.reward_preparation import FILE, reward_preparation
from irr_jax.experiments.rq2_report import load_run, report


def _bank(tmp_path, name, report_json, started="2026-01-01T00:00:00+00:00", finished="2026-01-01T00:00:42+00:00"):
    prefix = tmp_path / name
    (tmp_path / f"{name}.report.json").write_text(json.dumps(report_json))
    (tmp_path / f"{name}.command.json").write_text(json.dumps({"started": started, "finished": finished}))
    return str(prefix)


def test_positive_only_calibrated_and_vip_preparation(tmp_path):
    pos = _bank(tmp_path, "pos", {"tasks": {
        "0": {"bank_endpoints": 30, "labels_used": 0, "rule": "positive_only(acceptance=0.9)", "eta": 0.61},
        "1": {"bank_endpoints": 12, "labels_used": 0, "rule": "positive_only(acceptance=0.9)", "eta": 0.55}}})
    p = reward_preparation({"reward": "irr-decision", "bank": pos})
    assert (p["endpoints"], p["labels"], p["build_s"]) == (42, 0, 42.0)
    assert p["eta_rule"] == "positive_only(acceptance=0.9)" and p["calibration_s"] is None
    assert p["eta"] == {"0": 0.61, "1": 0.55}  # each task's own eta, as the report gave it
    cal = _bank(tmp_path, "cal", {"total_s": 900.5, "calibrated": {
        "labels_used": 200, "rule": "calibrated(target_sensitivity=0.9)", "eta": 0.694, "from_bank": pos}},
        finished="2026-01-01T00:15:01+00:00")
    c = reward_preparation({"reward": "irr-calibrated", "bank": cal})
    # its labels are the attempts it was calibrated on; its endpoints are those of the bank it came from
    assert (c["labels"], c["calibration_s"], c["endpoints"], c["build_s"]) == (200, 900.5, 42, 901.0)
    assert c["eta"] == 0.694
    missing = reward_preparation({"reward": "irr", "bank": str(tmp_path / "gone")})
    assert missing["labels"] is None and "no report beside the bank" in missing["note"]
    vip = tmp_path / "vip"
    vip.mkdir()
    (vip / "vip.json").write_text(json.dumps({"report": {"train_demos": 9, "frames": 300, "steps": 50,
                                                         "train_wall_s": 77.0, "device": "cpu"}}))
    v = reward_preparation({"reward": "vip", "vip": str(vip)})
    assert (v["labels"], v["demos"], v["frames"], v["train_s"], v["device"]) == (0, 9, 300, 77.0, "cpu")


def _run(path, reward, episodes, **flags):
    path.mkdir()
    rows = [{"env_steps": 0, "wall_s": 0.0, "success": 0.5, "wilson95": [0, 1]}]
    rows += [{"env_steps": 10 * i, "wall_s": 0.1 * i, "episodes": episodes, "successes": 1,
              "terminal_reward_sum": 1.0} for i in range(1, 4)]
    rows.append({"env_steps": 30, "wall_s": 0.35, "success": 0.6, "wilson95": [0, 1]})
    (path / "progress.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    (path / "config.json").write_text(json.dumps({"flags": {"reward": reward, "seed": 0, **flags}}))
    return path


def test_report_counts_the_oracles_labels_and_prefers_the_runs_own_record(tmp_path):
    oracle = _run(tmp_path / "oracle", "oracle", episodes=7)
    irr = _run(tmp_path / "irr", "irr-decision", episodes=5, bank=str(tmp_path / "gone"))
    # the run kept its bank's record at training time; the bank itself is gone since
    (irr / FILE).write_text(json.dumps({"reward": "irr-decision", "kind": "bank", "bank": "b", "endpoints": 195,
                                        "labels": 0, "eta_rule": "positive_only", "build_s": 12.0,
                                        "calibration_s": None}))
    out = report([load_run(f"oracle={oracle}"), load_run(f"irr={irr}")], tmp_path / "rep")
    assert out["runs"][0]["preparation"]["labels"] == 21  # 3 training epochs of 7 episodes, each labelled
    assert out["runs"][1]["preparation"]["endpoints"] == 195
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| oracle | oracle | 21 | verified success of each training episode |" in md
    assert "195 demo endpoints" in md and "build 12 s" in md
