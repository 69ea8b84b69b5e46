"""The checks a command makes on its flags and its output folder before it loads, compiles or writes anything.

    check_at_least(args, {"envs": 1, "batch": 1, "time_budget": 0})   # ValueError naming the flag and its value
    previous = guard_run_folder(out, overwrite=args.overwrite, resume=args.resume, marker="config.json")
    ...                                                                # load the inputs
    clear_run_outputs(out, RUN_OUTPUTS)                                # --overwrite: the old run goes, whole

A folder that holds another run is refused unless --overwrite (replace it) or --resume (continue that same run);
`--resume` of a folder with no run is refused too, so a typo never starts a fresh run by surprise.
"""

from __future__ import annotations

import json
import math
import pathlib
import shutil

from irr_jax.cli.run_record import flag_name


def check_at_least(args, minimums: dict[str, float]) -> None:
    """ValueError (one line: the flag, its value, the bound) for the first flag of `args` below its minimum or not
    a finite number."""
    for dest, low in minimums.items():
        value = getattr(args, dest)
        if value is None:
            continue
        if not math.isfinite(value) or value < low:
            raise ValueError(f"{flag_name(dest)} must be >= {low:g}, got {value}")


def run_files(out: pathlib.Path) -> list[str]:
    """The names in `out` (sorted; [] when it does not exist or is empty)."""
    return sorted(p.name for p in out.iterdir()) if out.is_dir() else []


def guard_run_folder(out, overwrite: bool, resume: bool, marker: str = "config.json",
                     resumable: bool = True) -> dict | None:
    """Refuse writing into `out` when it holds another run, unless overwrite or resume; refuse resume of a folder
    without a run (`marker`, the run's config file, absent). Returns the previous run's config (the marker's JSON)
    when resuming, else None. Nothing is written. `resumable=False`: a command without --resume (the refusal
    names --overwrite alone)."""
    out = pathlib.Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; expected a run folder")
    names = run_files(out)
    if resume and overwrite:
        raise ValueError("--resume continues the run in --out and --overwrite replaces it: give one of them")
    if resume:
        if marker not in names:
            raise ValueError(f"--resume: {out} holds no run to continue (no {marker}); drop --resume to start one")
        if not marker.endswith(".json"):
            return {}
        try:
            return json.loads((out / marker).read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"--resume: {out / marker} is not valid JSON ({e}); expected the run's config") from e
    if names and not overwrite:
        shown = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
        hint = " or --resume to continue that run" if resumable else ""
        raise ValueError(f"--out {out} already holds a run or other files ({shown}); pass --overwrite to replace "
                         f"them{hint}")
    return None


def clear_run_outputs(out, names) -> None:
    """Remove the outputs `names` (files or folders) of a previous run in `out`: --overwrite replaces a run whole,
    so its old checkpoints never sit beside the new config. Only these names go; anything else stays."""
    out = pathlib.Path(out)
    for name in names:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


def guard_files(paths, overwrite: bool, what: str) -> None:
    """Refuse writing `what` over files that exist (the first one named) unless overwrite. Nothing is written."""
    taken = [str(p) for p in paths if pathlib.Path(p).exists()]
    if taken and not overwrite:
        raise ValueError(f"{taken[0]} already exists ({what}); pass --overwrite to replace it")


def refused_output(out, overwrite: bool, kind: str, what: str) -> bool:
    """The guard of a command's `--out` (kind 'dir': a folder that holds anything; 'file': a file that exists) for
    commands that print their refusal themselves: True, after one line `error: ...` on stderr, when `out` is taken
    and not overwrite (the command then returns 2 before anything loads); False when it may write (no `out`)."""
    import sys

    if not out:
        return False
    try:
        if kind == "dir":
            guard_run_folder(out, overwrite, False, resumable=False)
        elif kind == "file":
            if pathlib.Path(out).is_dir():
                raise ValueError(f"--out {out} is a folder; expected a file")
            guard_files([out], overwrite, what)
        else:
            raise ValueError(f"kind must be dir or file, got {kind!r}")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return True
    return False


OVERWRITE_HELP = "replace what --out holds already (default: refuse, exit 2, before anything loads)"


def changed_flags(previous: dict, current: dict, free: set[str]) -> dict[str, tuple]:
    """The flags (dest -> (previous, current)) whose values differ between a run's recorded flags and this
    command's, except those in `free` and those the previous run did not record (newer flags)."""
    now = json.loads(json.dumps(current, default=str))
    return {k: (previous[k], v) for k, v in now.items() if k not in free and k in previous and previous[k] != v}
