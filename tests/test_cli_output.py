"""What the command line shows (issue 46, point 7): every flag has help text and --help shows its default;
`irr-jax --version`; piped, `irr-jax train` keeps stdout for its one JSON document; its progress bar counts every
epoch."""

from __future__ import annotations

import argparse
import importlib
import json
import types

import pytest

from irr_jax.cli.bench import BENCHMARKS
from irr_jax.cli.commands import COMMANDS
from irr_jax.cli.main import main

MODULES = {**{name: c.module for name, c in COMMANDS.items() if name != "bench"},
           **{f"bench {name}": module for name, (module, _) in BENCHMARKS.items()}}


class _Parsed(Exception):
    pass


def _parser(module: str, monkeypatch) -> argparse.ArgumentParser:
    """The command's parser, as its main builds it (with parse_args' additions), caught before it parses."""
    seen = []

    def catch(self, args=None, namespace=None):
        seen.append(self)
        raise _Parsed

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", catch)
    with pytest.raises(_Parsed):
        importlib.import_module(module).main([])
    return seen[-1]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_every_flag_has_help_and_help_shows_its_default(name, monkeypatch):
    ap = _parser(MODULES[name], monkeypatch)
    text = ap.format_help()
    for action in ap._actions:
        if not action.option_strings or action.dest == "help":
            continue
        flag = action.option_strings[-1]
        assert action.help and action.help.strip(), f"{name} {flag} has no help text"
        if action.default not in (None, False, [], argparse.SUPPRESS):
            assert "(default:" in ap._get_formatter()._get_help_string(action), f"{name} {flag}: no default shown"
    assert "(default:" in text or all(a.default in (None, False, [], argparse.SUPPRESS) for a in ap._actions
                                      if a.option_strings and a.dest != "help")


def test_train_help_shows_the_numbers_defaults(capsys):
    assert main(["train", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps to the terminal's width
    assert "parallel envs (default: 64)" in out and "physics: MuJoCo C or MJX (default: mujoco)" in out


def test_version(capsys):
    from importlib.metadata import PackageNotFoundError, version

    try:
        want = version("irr-jax")
    except PackageNotFoundError:
        want = "unknown (not installed)"
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"irr-jax {want}\n"


def test_piped_train_rows_go_to_stderr_and_the_end_prints_nothing(capsys):
    """Piped (pytest's captured stdout is no terminal), each epoch's JSON line goes to stderr: stdout stays for the
    summary alone, one JSON document (it used to get the rows, then `null`, then the summary)."""
    from irr_jax.cli.train import _row_printer

    show = _row_printer()
    show({"env_steps": 0, "success": 0.5})
    show({"env_steps": 6400})
    show(None)
    out, err = capsys.readouterr()
    assert out == ""
    assert [json.loads(line)["env_steps"] for line in err.splitlines()] == [0, 6400]


def test_progress_bar_counts_evaluated_epochs_too(capsys):
    """--epochs 4 --eval-every 2: the bar ends at 4/4 (it stopped at 2/4, skipping the evaluated epochs)."""
    from irr_jax.cli.train import _progress

    show = _progress(types.SimpleNamespace(time_budget=0.0, epochs=4))
    show({"env_steps": 0, "wall_s": 0.0, "success": 0.5})  # the base alone, before any epoch
    for e in range(1, 5):
        show({"env_steps": 100 * e, "wall_s": float(e), **({"success": 0.6} if e % 2 == 0 else {})})
    show(None)
    assert "4/4" in capsys.readouterr().err
