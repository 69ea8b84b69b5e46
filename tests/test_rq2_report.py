"""RQ2's report reads the learner's logs: the gain ratio at matched env steps, eq. 6's agreement counts, files."""

from __future__ import annotations

import json

import pytest

from irr_jax.experiments.rq2_report import gain_ratio, load_run, report, training_windows, validation_curve


def _log(path, evals, epochs, s_per_step):
    """evals: [(env_steps, success)]; epochs: [(env_steps, episodes, successes, r_T sum, accepted, acc. succ.)];
    wall clock: s_per_step per env step"""
    rows = [{"env_steps": s, "wall_s": s * s_per_step, "success": v, "wilson95": [0, 1]} for s, v in evals]
    for s, n, k, r, a, ak in epochs:
        row = {"env_steps": s, "wall_s": s * s_per_step, "episodes": n, "successes": k, "terminal_reward_sum": r}
        if a is not None:
            row.update(accepted=a, accepted_successes=ak)
        rows.append(row)
    rows.sort(key=lambda r: (r["env_steps"], "success" not in r))
    path.write_text("\n".join(json.dumps(r) for r in rows) + "\n")


def test_gain_ratio_agreement_and_report_files(tmp_path):
    oracle, irr = tmp_path / "oracle", tmp_path / "irr"
    oracle.mkdir()
    irr.mkdir()
    _log(oracle / "progress.jsonl", [(0, 0.5), (100, 0.7), (200, 0.9)],
         [(10 * i, 10, 6, 6.0, None, None) for i in range(1, 11)], 0.01)  # 0.1 s per 10-step epoch
    # IRR: at 150 env steps the oracle interpolates to 0.8 (gain 0.3); IRR's gain 0.24 -> ratio 0.8. Each epoch:
    # 4 successes all accepted, 2 of 6 failures accepted; 0.45 s per 15-step epoch
    _log(irr / "progress.jsonl", [(0, 0.5), (150, 0.74)], [(15 * i, 10, 4, 5.0, 6, 4) for i in range(1, 11)], 0.03)
    (irr / "summary.json").write_text(json.dumps({"reward": "irr", "final_eval": {
        "successes": 150, "episodes": 200, "success_rate": 0.75, "wilson95": [0.69, 0.8]}}))
    runs = [load_run(f"oracle={oracle}"), load_run(f"irr={irr}")]
    g = gain_ratio(validation_curve(runs[1][1])[::2], validation_curve(runs[0][1])[::2])
    assert g["oracle_success_interp"] == pytest.approx(0.8) and g["ratio"] == pytest.approx(0.8)
    tw = training_windows(runs[1][1])
    assert len(tw) == 1 and tw[0]["episodes"] == 100 and tw[0]["fpr"] == pytest.approx(20 / 60)
    assert tw[0]["sensitivity"] == pytest.approx(1.0) and tw[0]["mean_r_T"] == pytest.approx(0.5)
    out = report(runs, tmp_path / "report")
    assert out["runs"][1]["gain_vs_oracle"]["ratio"] == pytest.approx(0.8)
    cost = out["runs"][1]["cost"]  # (0.45 - 0.1) s more per epoch of 10 episodes
    assert cost["reward_ms_per_episode"] == pytest.approx(35.0) and cost["reward_share_of_epoch"] == pytest.approx(
        0.35 / 0.45)
    md = (tmp_path / "report" / "report.md").read_text()
    assert "FPR 20/60 = 33.3 %" in md and "150/200 = 75.0 %" in md
    assert (tmp_path / "report" / "curves.png").stat().st_size > 1000
    assert (tmp_path / "report" / "agreement.png").exists()
    fast = tmp_path / "fast"  # epochs quicker than the oracle's: timed under other load, no cost claimed
    fast.mkdir()
    _log(fast / "progress.jsonl", [(0, 0.5), (100, 0.6)], [(10 * i, 10, 4, 5.0, 6, 4) for i in range(1, 11)], 0.005)
    out = report([*runs, load_run(f"fast={fast}")], tmp_path / "report2")
    assert out["runs"][2]["cost"]["reward_ms_per_episode"] is None
    assert "timed under other CPU load" in (tmp_path / "report2" / "report.md").read_text()
    # beyond the oracle's log: no ratio, and a note that says why
    assert "note" in gain_ratio(([0, 300], [0.5, 0.9]), ([0, 200], [0.5, 0.9]))


def test_bad_run_specs_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="NAME=PATH"):
        load_run(str(tmp_path))
    with pytest.raises(FileNotFoundError, match="no progress log"):
        load_run(f"x={tmp_path}")
    (tmp_path / "progress.jsonl").write_text(json.dumps({"env_steps": 0, "episodes": 3}) + "\n")
    with pytest.raises(ValueError, match="base policy's validation row"):
        load_run(f"x={tmp_path}")


def _seed_run(path, seed, curve, selected, final, base="1100", stem=0, **flags):
    """A run directory: validation curve [(env_steps, success)], evaluation outcome strings of the selected and
    final controllers and of the base (the same episodes); `flags` go to config.json beside the seed."""
    path.mkdir()
    _log(path / "progress.jsonl", curve, [(s, 10, 5, 5.0, None, None) for s, _ in curve[1:]], 0.01)
    ev = lambda o: {"successes": o.count("1"), "episodes": len(o), "success_rate": o.count("1") / len(o),  # noqa
                    "wilson95": [0, 1], "outcomes": o}
    (path / "summary.json").write_text(json.dumps({"env_steps": curve[-1][0], "selected_eval": ev(selected),
                                                   "final_eval": ev(final), "base_eval": ev(base)}))
    (path / "config.json").write_text(json.dumps({"flags": {"seed": seed, **flags}}))


def test_runs_of_one_name_are_seeds_of_one_condition(tmp_path):
    # base 2/4 on the same episodes; oracle seeds select 4/4 and 3/4 (mean 0.875, gain 0.375); IRR 3/4 and 2/4
    # (mean 0.625, gain 0.125): ratio 1/3. Validation at 100 env steps: oracle 0.5 -> 0.9, 0.7; IRR 0.6, 0.6
    specs = [("oracle", 0, [(0, 0.5), (100, 0.9)], "1111", "1110"),
             ("oracle", 1, [(0, 0.5), (100, 0.7)], "1110", "1110"),
             ("irr", 0, [(0, 0.5), (100, 0.6), (200, 0.8)], "1110", "1100"),
             ("irr", 1, [(0, 0.5), (100, 0.6)], "0110", "1100")]
    runs = []
    for i, (name, seed, curve, sel, fin) in enumerate(specs):
        _seed_run(tmp_path / f"r{i}", seed, curve, sel, fin)
        runs.append(load_run(f"{name}={tmp_path / f'r{i}'}"))
    out = report(runs, tmp_path / "report")
    oracle, irr = out["conditions"]
    assert oracle["selected_eval"]["mean"] == pytest.approx(0.875)
    assert oracle["selected_eval"]["pooled_successes"] == 7
    assert oracle["selected_eval"]["sd"] == pytest.approx(0.25 / 2 ** 0.5)
    assert irr["selected_eval"]["gain_mean"] == pytest.approx(0.125)
    assert irr["selected_eval"]["seeds_better_than_base"] == 1
    assert irr["gain_vs_oracle"]["selected_eval"]["ratio"] == pytest.approx(1 / 3)
    # "0110" against the base "1100": one improved (episode 3), one worsened (episode 1)
    assert irr["seeds"][1]["selected_eval"]["paired_vs_base"] == {"episodes": 4, "improved": 1, "worsened": 1,
                                                                 "p_value": 1.0}
    # validation: the env steps every seed logged (0 and 100); gains 0.3 (oracle mean 0.8) and 0.1 -> 1/3
    assert irr["validation"]["env_steps"] == [0, 100]
    assert irr["gain_vs_oracle"]["validation"]["ratio"] == pytest.approx(1 / 3)
    assert [r["run"] for r in out["runs"]][:2] == ["oracle (seed 0)", "oracle (seed 1)"]
    md = (tmp_path / "report" / "report.md").read_text()
    assert "| oracle | — | 2 | 87.5 ± 17.7 (75–100) | 7/8" in md and (tmp_path / "report" / "seeds.png").exists()
    # runs of one condition that report different bases are not the same experiment
    _seed_run(tmp_path / "odd", 2, [(0, 0.5), (100, 0.6)], "1111", "1111", base="1000")
    with pytest.raises(ValueError, match="base evaluations differ"):
        report(runs + [load_run(f"irr={tmp_path / 'odd'}")], tmp_path / "report2")


def test_on_a_gpu_each_seed_gains_against_its_own_runs_base(tmp_path):
    # GPU runs whose base evaluations differ (floating point not reproducible between processes): seed 0's base
    # 2/4 -> 3/4 (+0.25), seed 1's base 1/4 -> 3/4 (+0.5): gain 0.375, not 0.75 - 0.375 from a pooled base
    runs = []
    for seed, base in ((0, "1100"), (1, "1000")):
        _seed_run(tmp_path / f"g{seed}", seed, [(0, 0.5), (100, 0.7)], "1110", "1110", base=base)
        summary = json.loads((tmp_path / f"g{seed}" / "summary.json").read_text())
        (tmp_path / f"g{seed}" / "summary.json").write_text(json.dumps({**summary, "device": "NVIDIA H100"}))
        runs.append(load_run(f"irr={tmp_path / f'g{seed}'}"))
    (cond,) = report(runs, tmp_path / "report")["conditions"]
    assert cond["selected_eval"]["gain_mean"] == pytest.approx(0.375)
    assert cond["selected_eval"]["seeds_better_than_base"] == 2
    assert cond["base_eval"]["per_run"] == ["2/4", "1/4"] and cond["base_eval"]["successes"] == 3
    assert "(per run: 2/4, 1/4)" in (tmp_path / "report" / "report.md").read_text()


def test_each_run_is_compared_with_the_oracle_of_its_own_residual_inputs(tmp_path):
    # privileged: oracle seeds select 4/4, 4/4 (gain 0.5); IRR 3/4, 3/4 (gain 0.25) -> 0.5.
    # exportable z_t: oracle 3/4, 3/4 (gain 0.25); IRR 3/4, 3/4 (gain 0.25) -> 1.0. Against the privileged oracle the
    # exportable IRR would read 0.5: the report must not mix the settings.
    priv = {"features": "privileged", "feature_pooling": "mean"}
    zt = {"features": "image", "feature_pooling": "grid2x2"}
    specs = [("oracle", "oracle", priv, "1111", [(0, 0.5), (100, 0.9)]),
             ("irr", "irr-decision", priv, "1110", [(0, 0.5), (100, 0.7)]),
             ("oracle-zt", "oracle", zt, "1110", [(0, 0.5), (100, 0.6)]),
             ("irr-zt", "irr-decision", zt, "1110", [(0, 0.5), (100, 0.6)])]
    runs = []
    for i, (name, reward, flags, sel, curve) in enumerate(specs):
        for seed in (0, 1):
            d = tmp_path / f"r{i}_{seed}"
            _seed_run(d, seed, curve, sel, sel, reward=reward, **flags)
            runs.append(load_run(f"{name}={d}"))
    assert runs[4][2]["inputs"] == "exportable: z_t grid2x2" and runs[0][2]["inputs"] == "privileged"
    out = report(runs, tmp_path / "report")
    by = {c["condition"]: c for c in out["conditions"]}
    assert by["irr"]["oracle_condition"] == "oracle" and by["irr-zt"]["oracle_condition"] == "oracle-zt"
    assert by["irr"]["gain_vs_oracle"]["selected_eval"]["ratio"] == pytest.approx(0.5)
    assert by["irr-zt"]["gain_vs_oracle"]["selected_eval"]["ratio"] == pytest.approx(1.0)
    assert "gain_vs_oracle" not in by["oracle-zt"]  # an oracle is the reference, not compared with the other one
    # per run, at matched env steps: validation gains 0.1 / 0.1 (exportable), 0.2 / 0.4 (privileged)
    rows = {r["run"]: r for r in out["runs"]}
    assert rows["irr-zt (seed 0)"]["gain_vs_oracle"]["ratio"] == pytest.approx(1.0)
    assert rows["irr (seed 1)"]["gain_vs_oracle"]["ratio"] == pytest.approx(0.5)
    assert rows["irr (seed 1)"]["oracle_run"] == "oracle (seed 1)"
    alone = report(runs[6:], tmp_path / "alone")["runs"][0]  # exportable IRR without its oracle: no ratio, a note
    assert alone["gain_vs_oracle"] == {"note": "no oracle run with these inputs"}
    md = (tmp_path / "report" / "report.md").read_text()
    assert "**irr-zt** (against oracle-zt)" in md and "| irr-zt | exportable: z_t grid2x2 | 2 |" in md
    # two settings under one name are two conditions: refused, naming both
    with pytest.raises(ValueError, match="residual inputs differ"):
        report([runs[2], ("irr", *runs[6][1:])], tmp_path / "report2")
