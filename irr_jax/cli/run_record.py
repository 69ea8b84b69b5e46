"""One config system for every `irr-jax` command: `--config FILE`, the resolved config, and the run record.

Every command parses its flags with `parse_args(parser, argv, command)`, which adds `--config FILE`:

    # pipeline.toml: one table per command, keys are the commands' flags (- or _ alike)
    [bank]
    pooling = "grid4x4"
    proprio_gate = "gripper.width"
    [train]
    reward = "irr"
    envs = 64
    hidden = "128,128"
    [bench.reward]
    quick = true

`irr-jax train --config pipeline.toml --seed 1` reads the `[train]` table; flags on the command line win over the
file, the file over the parser's defaults. A file may also be a run record (`command.json`, below) of the same
command: `irr-jax train --config runs/irr/command.json --seed 1 --out runs/irr_s1` replays that run's resolved
flags with one changed. `irr-jax run --config FILE` hands the same file to its stages (bank, train, report), so one
file configures the whole pipeline. Bad keys, types and choices are refused with one line naming the key, the file
and what was expected (exit 2).

While the dispatcher (`irr_jax.cli.main`) runs a command, `recording(command)` collects its resolved config (every
flag after defaults and the file) and the summary it printed (`cli_support.emit_summary`); the dispatcher writes
them with the command line, the package version, the start and end times and the exit status as the run record:
OUT/command.json in a run directory, OUT.command.json beside a path prefix (bank, windows), and X.command.json
beside a summary file X.json (eval, eval-base, bench)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import difflib
import json
import pathlib
import sys
import tomllib


@dataclasses.dataclass
class RunRecord:
    """What one command resolved and printed (filled while it runs; mutable on purpose, owned by `recording`)."""
    command: str
    config: dict | None = None
    config_file: str | None = None
    summary: dict | None = None


_ACTIVE: list[RunRecord] = []  # a stack: `irr-jax run` records each of its stages in its own record
_CHECK_ONLY: list[bool] = []  # non-empty inside `check_args`: parse_args stops after parsing


class _Parsed(Exception):
    """Raised by parse_args inside `check_args`: the flags parsed, nothing ran."""


def check_args(main, argv: list[str]) -> int:
    """0 when `main(argv)`'s flags (its --config file included) parse, else its exit status (2, its one-line error
    printed); the command's work is not run. `irr-jax run` checks every stage before the first one starts."""
    _CHECK_ONLY.append(True)
    try:
        main(argv)
    except _Parsed:
        return 0
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2
    finally:
        _CHECK_ONLY.pop()
    return 0


@contextlib.contextmanager
def recording(command: str):
    """Collect the resolved config and the summary of `command` while the block runs; yields the record."""
    record = RunRecord(command)
    _ACTIVE.append(record)
    try:
        yield record
    finally:
        _ACTIVE.pop()


def record_summary(summary: dict) -> None:
    """Keep `summary` as the running command's (the first one printed wins: a stage's own stays in its record)."""
    if _ACTIVE and _ACTIVE[-1].summary is None:
        _ACTIVE[-1].summary = summary


class ConfigError(ValueError):
    """A --config file that cannot configure this command (the message names the file, the key and the fix)."""


def flag_name(dest: str) -> str:
    """The option a flag's dest is spelled as on the command line ('eval_every' -> '--eval-every')."""
    return "--" + dest.replace("_", "-")


def _table_for(data: dict, command: str, path: str, known: set[str] | None, replay: bool) -> dict:
    """The keys `command` reads from a config file's tables ('bench reward' reads [bench.reward]), or from a run
    record's resolved flags (`replay`)."""
    if replay:
        made_by = " ".join(data["command"][1:1 + len(command.split())]) if isinstance(data["command"], list) else ""
        if made_by != command:
            raise ConfigError(f"--config {path} is the run record of `irr-jax {made_by}`, not of `irr-jax {command}`")
        return {k: v for k, v in data["config"].items() if k != "config"}
    top = [k for k, v in data.items() if not isinstance(v, dict)]
    if top:
        raise ConfigError(f"--config {path}: top-level key {top[0]!r} is read by no command; put it under a "
                          f"command's table, e.g. [{command.split()[0]}]")
    if known is not None:
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"--config {path}: [{unknown[0]}] is no command; tables are named by commands: "
                              f"{', '.join(sorted(known))}")
    table = data
    for part in command.split():
        table = table.get(part, {})
        if not isinstance(table, dict):
            raise ConfigError(f"--config {path}: [{command}] must be a table of flags, got {table!r}")
    if " " not in command:  # [bench] holds the benchmarks' tables, not flags of `irr-jax bench`
        table = {k: v for k, v in table.items() if not isinstance(v, dict)}
    return table


def load_config(path: str, command: str, known: set[str] | None = None) -> tuple[dict, bool]:
    """The flags (dest -> value) that config file `path` gives `command`, and whether the file is a run record;
    ConfigError when unreadable."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise ConfigError(f"--config {path}: no such file")
    try:
        if p.suffix == ".toml":
            data = tomllib.loads(p.read_text())
        elif p.suffix == ".json":
            data = json.loads(p.read_text())
        else:
            raise ConfigError(f"--config {path}: expected a .toml or .json file")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"--config {path}: not valid {p.suffix[1:].upper()}: {e}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"--config {path}: expected tables of flags, got {type(data).__name__}")
    replay = "command" in data and "config" in data  # a run record
    values = {k.replace("-", "_"): v for k, v in _table_for(data, command, path, known, replay).items()}
    return values, replay


def _checked(action: argparse.Action, value, where: str):
    """`value` from a config file as `action` would have parsed it from the command line, or ConfigError."""
    flag = action.option_strings[-1] if action.option_strings else action.dest
    if isinstance(action, argparse._StoreConstAction | argparse.BooleanOptionalAction):  # store_true/false too
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: {flag} is a switch: give true or false, got {value!r}")
        if isinstance(action, argparse._StoreConstAction) and not value:
            return action.default  # false: the flag not given
        return action.const if isinstance(action, argparse._StoreConstAction) else value
    many = isinstance(action, argparse._AppendAction) or action.nargs in ("*", "+")
    if many:
        if not isinstance(value, list):
            raise ConfigError(f"{where}: {flag} takes a list (it may be given more than once), got {value!r}")
        return [_one(action, v, flag, where) for v in value]
    return _one(action, value, flag, where)


def _one(action: argparse.Action, value, flag: str, where: str):
    if value is None:  # a run record's unset optional flag
        return None
    kind = action.type
    if isinstance(value, str) and callable(kind):
        try:
            value = kind(value)
        except (TypeError, ValueError, argparse.ArgumentTypeError):
            raise ConfigError(f"{where}: {flag} expects {getattr(kind, '__name__', kind)}, got {value!r}") from None
    elif kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConfigError(f"{where}: {flag} expects an integer, got {value!r}")
    elif kind is float and (isinstance(value, bool) or not isinstance(value, int | float)):
        raise ConfigError(f"{where}: {flag} expects a number, got {value!r}")
    elif kind is float:
        value = float(value)
    elif kind is None and not isinstance(value, str):
        raise ConfigError(f"{where}: {flag} expects a string (as typed on the command line, e.g. \"0,1\"), "
                          f"got {value!r}")
    if action.choices is not None and value not in action.choices:
        raise ConfigError(f"{where}: {flag} must be one of {', '.join(map(str, action.choices))}, got {value!r}")
    return value


def apply_config(ap: argparse.ArgumentParser, values: dict, where: str, replay: bool = False) -> dict:
    """Make `values` (dest -> value) the parser's defaults, so the command line still wins; ConfigError on a key
    that is no flag of the parser, a positional argument (skipped when `replay`ing a run record: those are given
    on the command line again), or a value of the wrong type or outside the choices. Returns the defaults set."""
    actions = {a.dest: a for a in ap._actions if a.option_strings and a.dest not in ("help", "config")}
    positional = {a.dest for a in ap._actions if not a.option_strings}
    defaults = {}
    for key, value in values.items():
        if key in positional and replay:
            continue
        if key in positional:
            raise ConfigError(f"{where}: {key!r} is a positional argument: give it on the command line")
        if key not in actions:
            near = difflib.get_close_matches(key, list(actions), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else f"; the flags: {', '.join(sorted(actions))}"
            raise ConfigError(f"{where}: {key!r} is no flag of this command{hint}")
        defaults[key] = _checked(actions[key], value, where)
        actions[key].required = False
    ap.set_defaults(**defaults)
    return defaults


def _config_arg(argv: list[str]) -> str | None:
    for i, a in enumerate(argv):
        if a == "--config" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--config="):
            return a.split("=", 1)[1]
    return None


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """--help with each flag's default after its help ("(default: 64)"); flags whose default says nothing (None, a
    switch's False) show none."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "%(default)" in text or not action.option_strings or action.default in (None, False, argparse.SUPPRESS) \
                or action.default == []:
            return text
        return f"{text} (default: %(default)s)"


class RawDescriptionDefaultsHelpFormatter(DefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """`DefaultsHelpFormatter` with the description kept as written (the commands whose --help is a docstring)."""


def parse_args(ap: argparse.ArgumentParser, argv: list[str] | None, command: str) -> argparse.Namespace:
    """`ap.parse_args(argv)` with `--config FILE` (see the module's docstring) and the resolved flags recorded for
    the running command's run record; --help shows every flag's default. A bad config file: one line on stderr and
    exit 2 (SystemExit)."""
    ap.formatter_class = {argparse.HelpFormatter: DefaultsHelpFormatter,
                          argparse.RawDescriptionHelpFormatter: RawDescriptionDefaultsHelpFormatter}.get(
        ap.formatter_class, ap.formatter_class)
    ap.add_argument("--config", metavar="FILE", help="flags from a TOML or JSON file's [COMMAND] table, or a run "
                    "record (command.json) of this command to replay; flags on the command line win")
    argv = list(sys.argv[1:] if argv is None else argv)
    path = None if "-h" in argv or "--help" in argv else _config_arg(argv)
    if path is not None:
        try:
            from irr_jax.cli.commands import COMMANDS

            values, replay = load_config(path, command, set(COMMANDS))
            from_file = apply_config(ap, values, f"--config {path} [{command}]", replay)
        except ConfigError as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(2) from None
    args = ap.parse_args(argv)
    if path is not None:  # a repeatable flag given on the command line replaces the file's list, not extends it
        for a in ap._actions:
            given = any(t == o or t.startswith(o + "=") for t in argv for o in a.option_strings)
            if isinstance(a, argparse._AppendAction) and a.dest in from_file and given:
                setattr(args, a.dest, getattr(args, a.dest)[len(from_file[a.dest]):])
    if _CHECK_ONLY:
        raise _Parsed
    if _ACTIVE and _ACTIVE[-1].config is None:
        _ACTIVE[-1].config = {k: v for k, v in vars(args).items() if k != "config"}
        _ACTIVE[-1].config_file = path
    return args


def record_path(out: str | None, kind: str) -> pathlib.Path | None:
    """Where the run record of a command whose output is `out` goes, or None when it wrote nothing there.
    kind: 'dir' (OUT/command.json), 'prefix' (OUT.command.json beside OUT.json ...), 'file' (X.command.json
    beside X.json)."""
    if not out:
        return None
    p = pathlib.Path(out)
    if kind == "dir":
        return p / "command.json" if p.is_dir() else None
    if kind == "prefix":
        made = p.parent.is_dir() and any(q.name.startswith(p.name + ".") for q in p.parent.iterdir())
        return p.with_name(p.name + ".command.json") if made else None
    if kind == "file":
        return p.with_name(p.stem + ".command.json") if p.is_file() else None
    raise ValueError(f"record kind must be dir, prefix or file, got {kind!r}")
