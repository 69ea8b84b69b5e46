"""One config system: `--config FILE` (TOML / JSON tables per command, or a run record to replay) on every command,
the command line winning over the file and the file over the defaults; bad files refused with one line and exit 2;
every output's run record (resolved config, summary) where the command wrote."""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np
import pytest

from irr_jax.cli import main
from irr_jax.cli.run_record import ConfigError, apply_config, load_config, record_path

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from test_demo_bank import _phi, _records  # noqa: E402  (a tiny phi and synthetic demos with sessions)
from test_rq2_report import _log  # noqa: E402  (the learner's log format, synthetic)


def _parser():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--reward", default="oracle", choices=["oracle", "irr"])
    ap.add_argument("--hidden", default="256,256")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--run", action="append", default=[])
    ap.add_argument("--out", required=True)
    ap.add_argument("checkpoint", nargs="?")
    return ap


def test_config_values_become_defaults_and_the_command_line_wins():
    ap = _parser()
    apply_config(ap, {"envs": "128", "lr": 1, "reward": "irr", "progress": True, "run": ["a=b"], "out": "x"}, "f")
    args = ap.parse_args(["--envs", "32"])  # --out is required, but the file gave it
    assert (args.envs, args.lr, args.reward, args.progress, args.run, args.out) == (32, 1.0, "irr", True, ["a=b"], "x")
    assert isinstance(args.lr, float)


@pytest.mark.parametrize("values, message", [
    ({"evns": 1}, "'evns' is no flag of this command (did you mean 'envs'?)"),
    ({"envs": 1.5}, "--envs expects an integer, got 1.5"),
    ({"envs": True}, "--envs expects an integer, got True"),
    ({"envs": "many"}, "--envs expects int, got 'many'"),
    ({"lr": "fast"}, "--lr expects float, got 'fast'"),
    ({"reward": "vip"}, "--reward must be one of oracle, irr, got 'vip'"),
    ({"hidden": [128, 128]}, "--hidden expects a string (as typed on the command line, e.g. \"0,1\")"),
    ({"progress": "yes"}, "--progress is a switch: give true or false, got 'yes'"),
    ({"run": "a=b"}, "--run takes a list"),
    ({"checkpoint": "c"}, "'checkpoint' is a positional argument: give it on the command line"),
])
def test_config_values_are_checked_like_the_command_line(values, message):
    with pytest.raises(ConfigError) as e:
        apply_config(_parser(), values, "f")
    assert str(e.value).startswith("f: ") and message in str(e.value)


def test_files_tables_and_run_records(tmp_path):
    toml = tmp_path / "pipeline.toml"
    toml.write_text('[train]\nenvs = 128\nreward-kind = "irr"\n[bench.reward]\nquick = true\n[bench]\nx = 1\n')
    assert load_config(str(toml), "train") == ({"envs": 128, "reward_kind": "irr"}, False)
    assert load_config(str(toml), "bench reward") == ({"quick": True}, False)
    assert load_config(str(toml), "bank") == ({}, False)  # a file may configure other stages only
    record = tmp_path / "command.json"
    record.write_text(json.dumps({"command": ["irr-jax", "train", "--envs", "8"],
                                  "config": {"envs": 8, "config": None}}))
    assert load_config(str(record), "train") == ({"envs": 8}, True)
    for text, suffix, message in [
        ("envs = 1\n", ".toml",
         "top-level key 'envs' is read by no command; put it under a command's table, e.g. [train]"),
        ("[trian]\nenvs = 1\n", ".toml", "[trian] is no command; tables are named by commands: "),
        ("[train\n", ".toml", "not valid TOML"),
        ("{", ".json", "not valid JSON"),
        ("[1]", ".json", "expected tables of flags, got list"),
        ("envs: 1", ".yaml", "expected a .toml or .json file"),
    ]:
        bad = tmp_path / f"bad{suffix}"
        bad.write_text(text)
        with pytest.raises(ConfigError) as e:
            load_config(str(bad), "train", {"train", "bank"})
        assert message in str(e.value), (text, str(e.value))
    with pytest.raises(ConfigError, match="is the run record of `irr-jax train`, not of `irr-jax bank`"):
        load_config(str(record), "bank")
    with pytest.raises(ConfigError, match="no such file"):
        load_config(str(tmp_path / "nope.toml"), "train")


def test_record_paths_follow_what_the_command_wrote(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "bank.json").write_text("{}")
    (tmp_path / "eval.json").write_text("{}")
    assert record_path(str(tmp_path / "run"), "dir") == tmp_path / "run" / "command.json"
    assert record_path(str(tmp_path / "bank"), "prefix") == tmp_path / "bank.command.json"
    assert record_path(str(tmp_path / "eval.json"), "file") == tmp_path / "eval.command.json"
    assert record_path(str(tmp_path / "missing"), "dir") is None  # refused before writing: no record either
    assert record_path(str(tmp_path / "missing"), "prefix") is None
    assert record_path(None, "file") is None


def test_report_from_a_config_file_records_its_resolved_flags_and_replays(tmp_path, capsys):
    runs = [tmp_path / "oracle", tmp_path / "irr"]
    for d in runs:
        d.mkdir()
        _log(d / "progress.jsonl", [(0, 0.5), (100, 0.7)], [(100, 10, 6, 6.0, None, None)], 0.01)
    cfg = tmp_path / "pipeline.toml"
    cfg.write_text(f'[report]\nrun = ["oracle={runs[0]}", "irr={runs[1]}"]\nout = "{tmp_path / "rep"}"\n')
    assert main(["report", "--config", str(cfg)]) == 0
    summary = json.loads(capsys.readouterr().out)
    record = json.loads((tmp_path / "rep" / "command.json").read_text())
    assert record["config"]["run"] == [f"oracle={runs[0]}", f"irr={runs[1]}"]
    assert record["config_file"] == str(cfg) and record["summary"] == summary and record["exit_status"] == 0
    # replay the record with one flag changed: the same runs into another directory
    assert main(["report", "--config", str(tmp_path / "rep" / "command.json"), "--out", str(tmp_path / "rep2")]) == 0
    again = json.loads((tmp_path / "rep2" / "command.json").read_text())
    assert again["config"] == {**record["config"], "out": str(tmp_path / "rep2")}
    capsys.readouterr()


@pytest.mark.parametrize("name, text, message", [
    ("cfg.toml", '[report]\nrnu = ["a=b"]\n',
     "error: --config {cfg} [report]: 'rnu' is no flag of this command (did you mean 'run'?)"),
    ("cfg.json", json.dumps({"command": ["irr-jax", "train"], "config": {"envs": 8}}),
     "error: --config {cfg} is the run record of `irr-jax train`, not of `irr-jax report`"),
    ("cfg.toml", "[report]\nout = 3\n", "error: --config {cfg} [report]: --out expects a string"),
])
def test_bad_config_is_one_line_exit_2_and_nothing_written(name, text, message, tmp_path, capsys):
    cfg = tmp_path / name
    cfg.write_text(text)
    assert main(["report", "--run", f"a={tmp_path}", "--out", str(tmp_path / "run"), "--config", str(cfg)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith(message.format(cfg=cfg)), err
    assert not (tmp_path / "run").exists()


def test_bank_records_its_resolved_config_beside_the_bank(tmp_path, capsys):
    from irr_jax.data.memory import InMemoryDemos
    from irr_jax.data.window_export import export_windows

    _phi().save(tmp_path / "policy")
    export_windows(InMemoryDemos(_records(np.random.default_rng(2), sessions=5, per_session=4), fps=5),
                   tmp_path / "windows")
    cfg = tmp_path / "bank.toml"
    cfg.write_text('[bank]\npooling = "mean"\neta_leave_out = "episode"\nk = 3\n')
    out = tmp_path / "banks" / "b"
    argv = ["bank", "--data", str(tmp_path / "windows"), "--policy", str(tmp_path / "policy"), "--out", str(out),
            "--config", str(cfg), "--k", "2"]
    assert main(argv) == 0
    capsys.readouterr()
    record = json.loads((tmp_path / "banks" / "b.command.json").read_text())
    built = json.loads((tmp_path / "banks" / "b.report.json").read_text())
    assert record["config"]["pooling"] == "mean" == built["config"]["pooling"]
    assert record["config"]["k"] == 2 == built["config"]["k"]  # the command line over the file
    assert record["summary"]["tasks"] == built["tasks"] and record["command"] == ["irr-jax", *argv]


def test_the_shipped_rq2_config_parses_for_every_command_it_configures(monkeypatch, capsys):
    import importlib

    import irr_jax.cli.run_record as run_record
    from irr_jax.cli import COMMANDS
    from irr_jax.cli import train as train_cli
    from irr_jax.cli.run_record import check_args

    cfg = str(pathlib.Path(__file__).parents[1] / "configs" / "rq2.toml")
    required = {"bank": ["--data", "d", "--policy", "p", "--out", "o"], "train": [], "report": ["--run", "a=b"]}
    for name, argv in required.items():
        assert load_config(cfg, name, set(COMMANDS))[0], f"configs/rq2.toml has no [{name}] table"
        assert check_args(importlib.import_module(COMMANDS[name].module).main, [*argv, "--config", cfg]) == 0, name
    assert capsys.readouterr().err == ""
    # the values land: train's own parser, given the file and one flag, resolves the documented recipe
    seen, real = {}, run_record.parse_args

    def stop_after_parsing(ap, argv, command):
        seen.update(vars(real(ap, argv, command)))
        raise SystemExit(0)

    monkeypatch.setattr(run_record, "parse_args", stop_after_parsing)
    with pytest.raises(SystemExit):
        train_cli.main(["--config", cfg, "--seed", "2"])
    assert (seen["envs"], seen["batch"], seen["hidden"], seen["utd"], seen["epochs"]) == (64, 256, "128,128", 8, 50)
    assert seen["no_replay_ckpt"] is True and seen["seed"] == 2 and seen["eval_every"] == 5


def test_a_repeatable_flag_on_the_command_line_replaces_the_files_list(tmp_path):
    from irr_jax.cli.run_record import parse_args

    cfg = tmp_path / "c.toml"
    cfg.write_text('[report]\nrun = ["a=1", "b=2"]\n')
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", action="append", required=True)
    assert parse_args(ap, ["--config", str(cfg)], "report").run == ["a=1", "b=2"]
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", action="append", required=True)
    assert parse_args(ap, ["--config", str(cfg), "--run", "c=3"], "report").run == ["c=3"]
