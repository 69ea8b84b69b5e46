"""`irr-jax run`, the main job: the real bank stage (a tiny phi, a window export), the training stage's flags and its
Ctrl-C, the real report stage, the summary's gain from the training stage's evaluation-layout reports, and bad
input refused with exit 2 before anything is written. (The training stage itself is `irr-jax train`, tested in
test_cli / test_experiments / test_irr_learner; the full job's numbers are measured in docs/benchmarks.md.)"""

from __future__ import annotations

import json
import pathlib
import sys

import numpy as np
import pytest

from irr_jax.cli import main
from irr_jax.cli import train as train_cli
from irr_jax.data.memory import InMemoryDemos
from irr_jax.data.window_export import export_windows
from irr_jax.rewards import ReferenceBank

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from test_demo_bank import _phi, _records  # noqa: E402  (a tiny phi and synthetic demos with sessions)
from test_rq2_report import _log  # noqa: E402  (the learner's log format, synthetic)


def _eval(k, n=100):
    return {"successes": k, "episodes": n, "success_rate": k / n, "wilson95": [k / n - 0.1, k / n + 0.1],
            "causes": {"success": k, "timeout": n - k}}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("main_job")
    phi = _phi()
    phi.save(root / "policy")
    records = _records(np.random.default_rng(4), sessions=5, per_session=8)
    export_windows(InMemoryDemos(records, fps=5), root / "windows")
    return root


def _fake_train(calls, status=0):
    def fake(argv):
        calls.append(argv)
        flags = dict(zip(argv[::2], argv[1::2], strict=False))
        out = pathlib.Path(flags["--out"])
        out.mkdir(parents=True, exist_ok=True)
        _log(out / "progress.jsonl", [(0, 0.5), (100, 0.7)], [(100, 10, 6, 5.0, 6, 5)], 0.01)
        if status == 0:
            (out / "summary.json").write_text(json.dumps({
                "reward": flags["--reward"], "env_steps": 100, "best_step": 100, "residual_beats_base": True,
                "eval_seeds": [0, 1], "base_eval": _eval(56), "final_eval": _eval(70),
                "selected_eval": {**_eval(74), "step": 100},
                "paired_vs_base": {"selected_eval": {"episodes": 100, "improved": 22, "worsened": 4,
                                                     "p_value": 5e-4}}}))
        print('{"not": "the job summary"}')  # the stage's own JSON stays off the job's stdout
        return status
    return fake


def test_main_job_builds_the_bank_trains_reports_and_sums_up(inputs, tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(train_cli, "main", _fake_train(calls))
    out = tmp_path / "run"
    argv = ["run", "--demos", str(inputs / "windows"), "--policy", str(inputs / "policy"), "--out", str(out),
            "--time-budget", "30"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary == json.loads((out / "summary.json").read_text())
    # the bank: the demos' successes outside the held-out session; RQ1's detector for the visual base: max pooling,
    # eta positive-only by leaving one bank session out (the held-out session judges it), the stillness gate
    bank = ReferenceBank.load(out / "bank" / "bank")
    report = json.loads((out / "bank" / "bank.report.json").read_text())
    assert bank.size(0) == report["tasks"]["0"]["bank_endpoints"] == 24  # 4 bank sessions x 6 successes
    assert report["config"]["eta_leave_out"] == "session" and report["tasks"]["0"]["labels_used"] == 0
    assert not report["tasks"]["0"]["eta_judged_on_its_own_sessions"]
    assert bank.spec.pooling == "max" and bank.stillness is not None
    assert summary["bank"]["eta"] == bank.eta[0] and summary["bank"]["tau"] == bank.tau[0]
    # the training stage got the CPU scale, the bank just built, phi and the budget asked; the default base is the
    # visual pi_0 (phi's own policy) with y-hat, the gripper gate and the exportable z_t inputs, 20 epochs
    (got,) = calls
    flags = dict(zip(got[::2], got[1::2], strict=False))
    assert flags["--bank"] == str(out / "bank" / "bank") and flags["--phi"] == str(inputs / "policy")
    assert flags["--reward"] == "irr-decision" and flags["--time-budget"] == "30.0" and flags["--envs"] == "64"
    assert flags["--base"] == "visual" and flags["--base-checkpoint"] == str(inputs / "policy")
    assert flags["--features"] == "image" and flags["--epochs"] == "20" and flags["--final-seeds"] == "0"
    assert flags["--bound-translation"] == "0.002" and flags["--bound-rotation"] == "0"
    assert report["config"]["proprio_gate"] == ["gripper.width"] and summary["base"] == "visual"
    assert "--progress" in got and "--resume" not in got
    # the gain is the selected combined controller's over the base alone, both on the evaluation layouts
    assert summary["gain"] == pytest.approx(0.18) and summary["selected_step"] == 100
    assert (out / "report" / "report.md").exists() and (out / "report" / "curves.png").exists()
    assert "base policy alone" in captured.err and "+18.0 points" in captured.err
    assert "the last policy            70/100 = 70.0 %" in captured.err  # shown, but the selected one is reported
    assert "22 fixed, 4 broken: exact McNemar p < 0.001" in captured.err and summary["paired_vs_base"]["improved"] == 22
    record = json.loads((out / "command.json").read_text())
    assert record["exit_status"] == 0 and record["command"][:2] == ["irr-jax", "run"]
    monkeypatch.chdir(tmp_path)  # no --out: the default run directory records its command too
    assert main(argv[:5]) == 0
    assert json.loads((tmp_path / "runs" / "main" / "command.json").read_text())["command"] == ["irr-jax", *argv[:5]]


def test_main_job_over_the_scripted_base_is_the_privileged_setting(inputs, tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(train_cli, "main", _fake_train(calls))
    out = tmp_path / "run"
    argv = ["run", "--base", "imperfect", "--demos", str(inputs / "windows"), "--policy", str(inputs / "policy"),
            "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    (got,) = calls
    flags = dict(zip(got[::2], got[1::2], strict=False))
    # eq. 5's graded score, no gate, the scale's 600 s and two base-noise seeds; the scripted base is train's default
    assert flags["--reward"] == "irr" and flags["--time-budget"] == "600" and flags["--final-seeds"] == "0,1"
    assert not {"--base", "--features", "--epochs", "--base-checkpoint"} & set(got)
    report = json.loads((out / "bank" / "bank.report.json").read_text())
    assert report["config"]["proprio_gate"] in ([], None) and summary["base"] == "imperfect"
    assert report["config"]["pooling"] == "grid4x4" and report["config"]["eta_leave_out"] == "episode"
    assert "privileged" in summary["what"]
    calls.clear()  # at the full scale the scripted base runs on MJX, the visual pi_0 stays on the physics it learned on
    assert main([*argv, "--scale", "full", "--out", str(tmp_path / "full")]) == 0
    assert calls[-1][calls[-1].index("--backend") + 1] == "mjx" and "--envs" in calls[-1]
    assert main([*argv[:1], *argv[3:], "--scale", "full", "--out", str(tmp_path / "full_visual")]) == 0
    assert calls[-1][calls[-1].index("--backend") + 1] == "mujoco"
    assert calls[-1][calls[-1].index("--envs") + 1] == "1024"


def test_main_job_ctrl_c_and_resume(inputs, tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(train_cli, "main", _fake_train(calls, status=130))
    out = tmp_path / "run"
    argv = ["run", "--demos", str(inputs / "windows"), "--policy", str(inputs / "policy"), "--out", str(out)]
    assert main(argv) == 130
    assert "--resume" in capsys.readouterr().err
    (out / "train" / "ckpt").mkdir(parents=True)
    monkeypatch.setattr(train_cli, "main", _fake_train(calls))
    assert main([*argv, "--resume"]) == 0
    assert "--resume" in calls[-1] and "[1/3] bank" not in capsys.readouterr().err  # the bank is kept


@pytest.mark.parametrize("extra, message", [
    (["--time-budget", "0"], "error: --time-budget must be > 0 s, got 0.0"),
    (["--policy", "{tmp}/nopolicy"], "error: --policy: {tmp}/nopolicy/policy.json missing"),
    (["--resume"], "error: --resume: no checkpoint in {tmp}/run/train/ckpt"),
    (["--demos", "{tmp}/nodemos"], "error: {tmp}/nodemos: no meta/info.json"),
    (["--proprio-gate", "grip"], "error: unknown proprioceptive dimension(s) ['grip']"),
])
def test_main_job_refuses_bad_input(extra, message, inputs, tmp_path, capsys):
    extra = [a.format(tmp=tmp_path) for a in extra]
    argv = ["run", "--demos", str(inputs / "windows"), "--policy", str(inputs / "policy"),
            "--out", str(tmp_path / "run"), *extra]
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert err[-1].startswith(message.format(tmp=tmp_path)), err


def test_main_job_config_file_sets_its_stages_checked_before_any_runs(inputs, tmp_path, monkeypatch, capsys):
    from irr_jax.cli.run_record import _CHECK_ONLY

    real_train, calls = train_cli.main, []
    fake = _fake_train(calls)
    # the check before the first stage parses with the real train parser; the stage itself is the fake
    monkeypatch.setattr(train_cli, "main", lambda argv: real_train(argv) if _CHECK_ONLY else fake(argv))
    cfg = tmp_path / "pipeline.toml"
    cfg.write_text('[run]\nseed = 3\n[train]\nenvs = 128\ntau = 0.01\n[bank]\nk = 3\n')
    out = tmp_path / "run"
    argv = ["run", "--demos", str(inputs / "windows"), "--policy", str(inputs / "policy"), "--out", str(out),
            "--time-budget", "30", "--config", str(cfg)]
    assert main(argv) == 0
    capsys.readouterr()
    (got,) = calls
    flags = dict(zip(got[::2], got[1::2], strict=False))
    assert "--envs" not in got and "--tau" not in got  # the table's values, read by train from the file, win
    assert flags["--config"] == str(cfg) and flags["--seed"] == "3" and flags["--batch"] == "256"
    bank_record = json.loads((out / "bank" / "bank.command.json").read_text())
    assert bank_record["config"]["k"] == 3 and bank_record["config"]["pooling"] == "max"  # the visual base's detector
    assert json.loads((out / "command.json").read_text())["config"]["seed"] == 3
    for table, message in [("[train]\nenvz = 128\n", "[train]: 'envz' is no flag of this command"),
                           ("[train]\nout = 'x'\n", "[train] out is set by `irr-jax run` itself")]:
        cfg.write_text(table)
        calls.clear()
        assert main([*argv[:6], str(tmp_path / "bad"), "--config", str(cfg)]) == 2
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        assert len(err) == 1 and err[0].startswith(f"error: --config {cfg}") and message in err[0], err
        assert not (tmp_path / "bad").exists() and not calls  # refused before the bank stage
