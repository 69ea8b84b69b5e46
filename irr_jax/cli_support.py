"""What every command line of the project shares: its summary as a table on a terminal and as JSON when piped (or
with IRR_JAX_JSON=1), a one-line error and exit 2 on bad input (missing files, refused configs), nothing else on
standard output."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable

BAD_INPUT = (ValueError, FileNotFoundError, FileExistsError, KeyError)


def _rows(value, prefix: str = "", depth: int = 0):
    """(dotted key, shown value) pairs: nested dicts flattened two levels deep, anything deeper or long as JSON."""
    if isinstance(value, dict) and depth < 2:
        for k, v in value.items():
            yield from _rows(v, f"{prefix}.{k}" if prefix else str(k), depth + 1)
        return
    if isinstance(value, float):
        text = f"{value:.6g}"
    elif isinstance(value, str):
        text = value
    else:
        text = json.dumps(value, default=str)
    yield prefix, text if len(text) <= 100 else text[:97] + "..."


def summary_table(summary: dict) -> str:
    """The summary as a two-column text table (what a person reads on a terminal)."""
    rows = list(_rows(summary))
    width = max((len(k) for k, _ in rows), default=0)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in rows)


def wants_json(stream=None) -> bool:
    """True when the stream (standard output) is not a terminal, or IRR_JAX_JSON=1 asks for JSON anyway."""
    stream = sys.stdout if stream is None else stream
    return os.environ.get("IRR_JAX_JSON", "") not in ("", "0") or not getattr(stream, "isatty", lambda: False)()


def emit_summary(summary: dict, stream=None, table: Callable[[dict], str] | None = None) -> None:
    """Print a command's summary: JSON when standard output is not a terminal (or IRR_JAX_JSON=1), else a table
    (`table(summary)`, default `summary_table`); the summary also goes into the command's run record."""
    from irr_jax.cli.run_record import record_summary

    record_summary(summary)
    stream = sys.stdout if stream is None else stream
    text = json.dumps(summary, indent=2, default=str) if wants_json(stream) else (table or summary_table)(summary)
    print(text, file=stream)


def run_json(thunk: Callable[[], dict]) -> int:
    """Call `thunk`; print its summary (`emit_summary`) and return 0, or print `error: ...` on stderr and return 2."""
    try:
        summary = thunk()
    except BAD_INPUT as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    emit_summary(summary)
    return 0


def int_list(text: str, flag: str, minimum: int | None = None, nonempty: bool = False) -> tuple[int, ...]:
    """Comma-separated integers of option `flag` ('0,1,2' -> (0, 1, 2); '' -> ()); ValueError naming the flag, the
    text and the bad item (a one-line error and exit 2 in every command), as for one below `minimum`."""
    out = []
    for t in (t.strip() for t in text.split(",")):
        if not t:
            continue
        try:
            out.append(int(t))
        except ValueError:
            raise ValueError(f"{flag} must be comma-separated integers (e.g. 0,1), got {text!r}: {t!r} is not "
                             "one") from None
        if minimum is not None and out[-1] < minimum:
            raise ValueError(f"{flag} must be integers >= {minimum}, got {text!r}")
    if nonempty and not out:
        raise ValueError(f"{flag} needs at least one integer, got {text!r}")
    return tuple(out)


def name_list(text: str) -> tuple[str, ...]:
    """Comma-separated names ('a, b' -> ('a', 'b'); 'none' or '' -> ())."""
    return () if text.strip().lower() == "none" else tuple(t.strip() for t in text.split(",") if t.strip())


def split_names(text: str, flag: str) -> tuple[str, ...]:
    """Comma-separated layout-set names of option `flag`, each one of `irr_jax.envs.layouts.SPLITS` (ValueError
    naming the flag and the unknown ones; an empty list too)."""
    from irr_jax.envs.layouts import SPLITS

    names = name_list(text)
    bad = [n for n in names if n not in SPLITS]
    if bad or not names:
        raise ValueError(f"{flag}: unknown or no layout set(s) {bad or [text]}; choose from {sorted(SPLITS)}")
    return names


def pick_subcommand(argv: list[str], names, usage: str, kind: str) -> tuple[str, list[str]] | int:
    """`PROG NAME ARGS` -> (NAME, ARGS); or the exit status when there is nothing to run: --help (the usage on
    standard output, 0), no NAME (the usage on stderr, 2), an unknown NAME (one line naming the choices, 2)."""
    if not argv or argv[0] in ("-h", "--help"):
        print(usage, end="", file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    if argv[0] not in names:
        print(f"error: unknown {kind} {argv[0]!r}; choose from {', '.join(names)}", file=sys.stderr)
        return 2
    return argv[0], argv[1:]
