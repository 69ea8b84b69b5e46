"""`irr-jax`: every command answers --help under its own name, refuses bad input with exit 2 and one line, leaves
no run directory behind a refusal, and records how a run directory was made."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import pytest

from irr_jax.cli import COMMANDS, main

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from test_rq2_report import _log  # noqa: E402  (the learner's log format, synthetic)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_has_help_under_its_own_name(name, capsys):
    assert main([name, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: irr-jax {name} ")
    assert "--help" in out


def test_dispatcher_lists_commands_and_refuses_unknown_ones(capsys):
    assert main(["--help"]) == 0
    listing = capsys.readouterr().out
    for name in COMMANDS:
        assert f"\n  {name} " in listing
    assert main([]) == 2  # no command: the listing on stderr, exit 2
    assert "commands:" in capsys.readouterr().err
    assert main(["trian"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: unknown command 'trian'; choose from {', '.join(COMMANDS)}"]


@pytest.mark.parametrize("argv, message", [
    (["train", "--reward", "irr"], "error: --reward irr needs --bank and --phi"),
    (["train", "--reward", "irr-decision", "--bank", "{tmp}/b"], "error: --reward irr-decision needs --bank and --phi"),
    (["train", "--features", "image", "--out", "{tmp}/run"], "error: --features image needs --phi"),
    (["train", "--init-alpha", "0", "--out", "{tmp}/run"], "error: init_alpha must be > 0"),
    (["train", "--tau", "1.5", "--out", "{tmp}/run"], "error: tau must be in (0, 1]"),
    (["train", "--envs", "0", "--out", "{tmp}/run"], "error: --envs must be >= 1, got 0"),
    (["train", "--envs", "-4", "--out", "{tmp}/run"], "error: --envs must be >= 1, got -4"),
    (["train", "--batch", "0", "--out", "{tmp}/run"], "error: --batch must be >= 1, got 0"),
    (["train", "--eval-every", "0", "--out", "{tmp}/run"], "error: --eval-every must be >= 1, got 0"),
    (["train", "--time-budget", "-1", "--out", "{tmp}/run"], "error: --time-budget must be >= 0, got -1.0"),
    (["train", "--time-budget", "nan", "--out", "{tmp}/run"], "error: --time-budget must be >= 0, got nan"),
    (["train", "--resume", "--out", "{tmp}/run"], "error: --resume: {tmp}/run holds no run to continue"),
    (["train", "--hidden", "256,x", "--out", "{tmp}/run"],
     "error: --hidden must be comma-separated integers (e.g. 0,1), got '256,x': 'x' is not one"),
    (["train", "--final-seeds", "0,-1", "--out", "{tmp}/run"], "error: --final-seeds must be integers >= 0"),
    (["eval", "{tmp}/nockpt", "--seeds", "0,a"], "error: --seeds must be comma-separated integers"),
    (["bank", "--data", "d", "--policy", "p", "--out", "{tmp}/run/b", "--holdout-sessions", "4;5"],
     "error: --holdout-sessions must be comma-separated integers"),
    (["train-base", "--data", "d", "--out", "{tmp}/run", "--val-sessions", ""],
     "error: --val-sessions needs at least one integer"),
    (["train", "--reward", "irr-calibrated", "--bank", "{tmp}/nobank", "--phi", "{tmp}/nopolicy"],
     "error: {tmp}/nopolicy/policy.json missing"),
    (["calibrate", "--policy", "{tmp}/nopolicy", "--bank", "{tmp}/nobank"], "error: {tmp}/nopolicy/policy.json"),
    (["calibrate", "--policy", "p", "--bank", "b", "--base-checkpoint", "{tmp}/pi0"],
     "error: the imperfect scripted base takes no checkpoint (got {tmp}/pi0)"),
    (["calibrate", "--policy", "p", "--bank", "b", "--residual", "{tmp}/ckpt", "--base", "visual"],
     "error: --residual: the base is the one its checkpoint names; drop --base and --base-checkpoint"),
    (["calibrate", "--policy", "p", "--bank", "b", "--eta-rule", "unsupervised"],
     "error: --eta-rule unsupervised chooses the eta that --calibrate OUT writes: give --calibrate"),
    (["calibrate", "--policy", "p", "--bank", "b", "--residual", "{tmp}/nockpt"],
     "error: cannot load {tmp}/nockpt: no complete best checkpoint"),
    (["nearmiss", "--from", "{tmp}/nm", "--out", "{tmp}/run", "--vip", "{tmp}/vip"],
     "error: --vip needs --vip-demos"),
    (["bank", "--data", "{tmp}/nodata", "--policy", "{tmp}/nopolicy", "--out", "{tmp}/run/bank"],
     "error: {tmp}/nodata: no meta/info.json"),
    (["eval", "{tmp}/nockpt"], "error: cannot load {tmp}/nockpt: no complete checkpoint"),
    (["export", "{tmp}/nockpt", "{tmp}/run"], "error: no complete checkpoint in {tmp}/nockpt"),
    (["video", "--layout", "50", "--out", "{tmp}/run"], "error: --layout must be in 0..49 (got 50)"),
    (["relabel", "--policy", "{tmp}/nopolicy", "--out", "{tmp}/run/r.npz", "--expert-fraction", "1.5"],
     "error: expert_fraction must be a probability in [0, 1], got 1.5"),
    (["demos", "--out", "{tmp}/run", "--sessions", "0"], "error: sessions (0) and per_session (49) must be >= 1"),
    (["demos", "--out", "{tmp}/run", "--camera", "wrist", "--shift", "camera"],
     "error: --shift camera moves the third-person camera"),
    (["eval-base", "--task", "bogus"], "error: unknown env 'bogus'"),
    (["eval-base", "--policy", "visual", "--checkpoint", "{tmp}/nopolicy"], "error: {tmp}/nopolicy/policy.json"),
    (["nearmiss", "--from", "{tmp}/nm", "--out", "{tmp}/run"],
     "error: --from scores an existing dataset: it needs --policy and --bank, or --vip"),
    (["nearmiss", "--from", "{tmp}/run", "--out", "{tmp}/run", "--policy", "p", "--bank", "b=c"],
     "error: --out {tmp}/run is the --from dataset"),
    (["nearmiss", "--from", "{tmp}/nm", "--out", "{tmp}/run", "--ablation-inputs", "{tmp}/run/o.npz"],
     "error: --ablation-inputs needs --policy (phi) and --demos"),
    (["video", "--bank", "{tmp}/nobank", "--out", "{tmp}/run"], "error: --bank and --phi go together"),
    (["report", "--run", "oracle={tmp}/nolog", "--out", "{tmp}/run"],
     "error: run 'oracle': no progress log at {tmp}/nolog"),
])
def test_bad_input_is_one_line_exit_2_and_no_run_directory(argv, message, tmp_path, capsys):
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith(message.format(tmp=tmp_path)), err
    assert not (tmp_path / "run").exists()


def test_run_directory_records_its_command(tmp_path, capsys):
    oracle, irr, out = tmp_path / "oracle", tmp_path / "irr", tmp_path / "report"
    for d in (oracle, irr):
        d.mkdir()
    _log(oracle / "progress.jsonl", [(0, 0.5), (100, 0.7), (200, 0.9)], [(100, 10, 6, 6.0, None, None)], 0.01)
    _log(irr / "progress.jsonl", [(0, 0.5), (150, 0.74)], [(150, 10, 4, 5.0, 6, 4)], 0.03)
    argv = ["report", "--run", f"oracle={oracle}", "--run", f"irr={irr}", "--out", str(out)]
    assert main(argv) == 0
    assert (out / "report.md").exists()
    record = json.loads((out / "command.json").read_text())
    assert record["command"] == ["irr-jax", *argv] and record["exit_status"] == 0
    assert record["started"] <= record["finished"]
    capsys.readouterr()


def test_console_script_is_installed():
    exe = pathlib.Path(sys.executable).parent / "irr-jax"
    assert exe.exists(), f"{exe} missing: install the project (pip install -e .) to get the irr-jax command"
    done = subprocess.run([str(exe), "--help"], capture_output=True, text=True, check=False)
    assert done.returncode == 0 and "commands:" in done.stdout


def test_train_progress_bar_follows_the_budget_and_validation(capsys):
    import argparse

    from irr_jax.cli.train import _progress

    show = _progress(argparse.Namespace(time_budget=20.0, epochs=1000))
    show({"env_steps": 0, "wall_s": 0.0, "success": 0.48})  # row 0: the base alone
    show({"env_steps": 6400, "wall_s": 8.2})
    show({"env_steps": 12800, "wall_s": 30.0, "success": 0.5})  # past the budget: the bar stops at its total
    show(None)
    err = capsys.readouterr().err
    assert "20/20 s" in err and "env_steps=12800" in err and "validation=0.5" in err
    show = _progress(argparse.Namespace(time_budget=0.0, epochs=3))  # no budget: one tick per training epoch
    # (train_with_selection logs one row per epoch, an evaluated epoch's validation merged into its row)
    for row in ({"env_steps": 0, "wall_s": 0.0, "success": 0.48}, {"env_steps": 64, "wall_s": 1.0},
                {"env_steps": 128, "wall_s": 2.0}):
        show(row)
    show(None)
    assert "2/3" in capsys.readouterr().err


def test_summaries_are_tables_on_a_terminal_and_json_when_piped(monkeypatch, capsys):
    import io

    from irr_jax.cli_support import emit_summary

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    summary = {"episodes": 50, "success_rate": 0.5612345678, "wilson95": [0.42, 0.69],
               "causes": {"success": 28, "timeout": 22}, "note": "x" * 300}
    tty = Terminal()
    monkeypatch.delenv("IRR_JAX_JSON", raising=False)
    emit_summary(summary, tty)
    lines = tty.getvalue().splitlines()
    assert any(line.split() == ["causes.timeout", "22"] for line in lines)
    assert any(line.split() == ["success_rate", "0.561235"] for line in lines)
    assert all(len(line) < 140 for line in lines)  # a long value is cut, not wrapped
    piped = io.StringIO()
    emit_summary(summary, piped)
    assert json.loads(piped.getvalue()) == summary
    monkeypatch.setenv("IRR_JAX_JSON", "1")
    tty = Terminal()
    emit_summary(summary, tty)
    assert json.loads(tty.getvalue()) == summary


def test_bench_runs_a_benchmark_and_refuses_unknown_ones(tmp_path, capsys):
    from irr_jax.cli.bench import BENCHMARKS

    out = tmp_path / "reward.json"
    assert main(["bench", "reward", "--quick", "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)  # piped (not a terminal): the report as JSON, nothing else
    assert printed == json.loads(out.read_text())
    assert printed["knn"] and all(r["ms"] > 0 and r["tflops"] > 0 for r in printed["knn"])
    assert printed["matmul_ceiling_tflops_fp32_highest"] > 0  # the ratio's denominator, measured in the run
    assert main(["bench", "--help"]) == 0
    listing = capsys.readouterr().out
    assert all(f"\n  {name} " in listing for name in BENCHMARKS)
    assert main(["bench", "reward", "--help"]) == 0
    assert capsys.readouterr().out.startswith("usage: irr-jax bench reward ")
    assert main(["bench", "rewrad"]) == 2
    assert capsys.readouterr().err.strip() == ("error: unknown benchmark 'rewrad'; choose from "
                                               f"{', '.join(BENCHMARKS)}")
    assert main(["bench", "reward", "--bogus"]) == 2
