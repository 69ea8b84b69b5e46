"""Piped, the standard output of every command is one JSON document (issue 46, point 7): its summary, and nothing
else (progress, tables and per-case rows go to stderr); a refused command prints nothing there.

pytest's captured stdout is not a terminal, so `irr_jax.cli.main.main` takes the piped path. The commands that run
in seconds on tiny input run for real (report, bench reward --quick); demos and eval-base run their command line with
the library's work stubbed (the command's own printing is what is checked); the main job's stdout is checked by
tests/test_main_job.py. Every command and every benchmark is run once refused. `--help` and `--version` print text
by convention and are not summaries."""

from __future__ import annotations

import json

import pytest

from irr_jax.cli.bench import BENCHMARKS
from irr_jax.cli.commands import COMMANDS
from irr_jax.cli.main import main


def _one_document(text: str) -> dict:
    """The one JSON document `text` holds (json.loads fails on anything before or after it: 'Extra data')."""
    doc = json.loads(text)
    assert isinstance(doc, dict), doc
    return doc


def test_report_prints_one_document(tmp_path, capsys):
    from test_cli import _log

    oracle, irr = tmp_path / "oracle", tmp_path / "irr"
    for d in (oracle, irr):
        d.mkdir()
    _log(oracle / "progress.jsonl", [(0, 0.5), (100, 0.7), (200, 0.9)], [(100, 10, 6, 6.0, None, None)], 0.01)
    _log(irr / "progress.jsonl", [(0, 0.5), (150, 0.74)], [(150, 10, 4, 5.0, 6, 4)], 0.03)
    assert main(["report", "--run", f"oracle={oracle}", "--run", f"irr={irr}", "--out", str(tmp_path / "r")]) == 0
    doc = _one_document(capsys.readouterr().out)
    assert doc == json.loads((tmp_path / "r" / "command.json").read_text())["summary"]


def test_bench_prints_one_document_and_its_rows_go_to_stderr(tmp_path, capsys):
    out = tmp_path / "reward.json"
    out.write_text("{}")
    assert main(["bench", "reward", "--quick", "--out", str(out), "--overwrite"]) == 0
    printed, err = capsys.readouterr()
    assert _one_document(printed) == json.loads(out.read_text())
    assert len([json.loads(line) for line in err.splitlines() if line.startswith("{")]) == 2  # the kNN cases


def test_demos_and_eval_base_print_one_document(tmp_path, monkeypatch, capsys):
    """The command line's own printing, the library's work stubbed (collecting demos or 50 episodes: not seconds)."""
    import irr_jax.cli.demos as demos_cli  # stub the name the command calls, bound when irr_jax.cli.demos loaded
    import irr_jax.cli.eval_base as eval_base

    monkeypatch.setattr(demos_cli, "collect", lambda cfg, out, overwrite=False: {"episodes": 0, "out": str(out)})
    assert main(["demos", "--out", str(tmp_path / "d")]) == 0
    assert _one_document(capsys.readouterr().out) == {"episodes": 0, "out": str(tmp_path / "d")}
    monkeypatch.setattr(eval_base, "evaluate", lambda *a, **k: {"episodes": 1, "successes": 1, "success_rate": 1.0})
    assert main(["eval-base", "--policy", "expert", "--out", str(tmp_path / "e.json")]) == 0
    doc = _one_document(capsys.readouterr().out)
    assert doc == json.loads((tmp_path / "e.json").read_text()) and doc["policy"] == "expert"


REFUSED = {  # one refused invocation of every command: exit 2, one line on stderr, nothing on stdout
    "run": ["run", "--time-budget", "0", "--out", "{tmp}/run"],
    "demos": ["demos", "--out", "{tmp}/run", "--sessions", "0"],
    "windows": ["windows", "--data", "{tmp}/nodata", "--out", "{tmp}/run/w"],
    "relabel": ["relabel", "--policy", "{tmp}/nopolicy", "--out", "{tmp}/run/r.npz", "--expert-fraction", "1.5"],
    "pretrain": ["pretrain", "--out", "{tmp}/run", "--cameras", "bogus"],
    "probe": ["probe", "--backbone", "{tmp}/nobb", "--train-scenes", "5"],
    "train-base": ["train-base", "--data", "d", "--out", "{tmp}/run", "--val-sessions", ""],
    "train-vip": ["train-vip", "--data", "{tmp}/nodata", "--out", "{tmp}/run"],
    "ship-policy": ["ship-policy", "--run", "{tmp}/norun", "--dest", "{tmp}/run"],
    "random-phi": ["random-phi", "--policy", "{tmp}/nopolicy", "--out", "{tmp}/run"],
    "bank": ["bank", "--data", "{tmp}/nodata", "--policy", "{tmp}/nopolicy", "--out", "{tmp}/run/bank"],
    "calibrate": ["calibrate", "--policy", "{tmp}/nopolicy", "--bank", "{tmp}/nobank"],
    "train": ["train", "--envs", "0", "--out", "{tmp}/run"],
    "eval": ["eval", "{tmp}/nockpt"],
    "eval-base": ["eval-base", "--task", "bogus"],
    "layout-difficulty": ["layout-difficulty", "--splits", "bogus", "--out", "{tmp}/run"],
    "nearmiss": ["nearmiss", "--from", "{tmp}/nm", "--out", "{tmp}/run", "--vip", "{tmp}/vip"],
    "ablation": ["ablation", "--from", "{tmp}/nods", "--demos", "wrist={tmp}/nodemos", "--policy", "{tmp}/nopolicy",
                 "--out", "{tmp}/run"],
    "report": ["report", "--run", "oracle={tmp}/nolog", "--out", "{tmp}/run"],
    "export": ["export", "{tmp}/nockpt", "{tmp}/run"],
    "export-parity": ["export-parity", "{tmp}/nockpt"],
    "video": ["video", "--layout", "50", "--out", "{tmp}/run"],
    **{f"bench {name}": ["bench", name, "--out", "{tmp}/taken.json"] for name in BENCHMARKS},  # an --out there
}


def test_every_command_has_a_refused_case():
    assert {n.split()[0] for n in REFUSED} == set(COMMANDS)
    assert {n.split()[1] for n in REFUSED if n.startswith("bench ")} == set(BENCHMARKS)


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_a_refused_command_prints_nothing_on_stdout(name, tmp_path, capsys):
    (tmp_path / "taken.json").write_text("{}")
    assert main([a.format(tmp=tmp_path) for a in REFUSED[name]]) == 2
    out, err = capsys.readouterr()
    assert out == "", out
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert not (tmp_path / "run").exists()
