"""`irr-jax COMMAND [ARGS]`: every stage of the pipeline behind one console script.

    irr-jax run                                                      # the main job (<= 15 min on a CPU)
    irr-jax demos --out data/demos                                   # collect the teleoperation stand-in demos
    irr-jax windows --data data/demos --out assets/demos/pi0_windows # the demos' windows alone (for banks)
    irr-jax train-base --data data/demos --out runs/pi0              # imitation-train the visual base policy
    irr-jax relabel --policy runs/pi0/policy --out runs/pi0_d1.npz   # DAgger rows: its own states, expert labels
    irr-jax train-vip --data data/demos --out runs/vip                # an external reward's encoder (VIP)
    irr-jax bank --data data/demos --policy assets/policies/visual_pi0 --pooling grid4x4 --out runs/banks/pi0_g4
    irr-jax calibrate --policy assets/policies/visual_pi0 --bank runs/banks/pi0_g4 --sampled 200 --seed 1 \\
        --calibrate runs/banks/pi0_g4_cal                            # eq. 6's eta from labelled attempts
    irr-jax train --reward irr --bank runs/banks/pi0_g4 --phi assets/policies/visual_pi0 --out runs/irr
    irr-jax eval runs/irr/ckpt --best --seeds 0,1,2,3                # combined controller, evaluation layouts
    irr-jax eval-base --policy imperfect                             # a base policy alone
    irr-jax nearmiss --out data/nearmiss --policy assets/policies/visual_pi0 --bank positive=runs/banks/pi0_g4
    irr-jax report --run oracle=A/progress.jsonl --run irr=B/progress.jsonl --out docs/results/rq2
    irr-jax export runs/irr/ckpt exported/ --best                    # residual weights for the NumPy runtime
    irr-jax video --out runs/render --policy imperfect               # an episode as MP4 and frame grids
    irr-jax bench reward --quick                                     # a benchmark's report (JSON when piped)

Each command is its module's own parser (`irr-jax COMMAND --help` lists its flags with units and defaults) and
keeps its exit codes: 0 done, 2 bad input with a one-line message on stderr. Every command takes `--config FILE`
(a TOML or JSON file with one table of flags per command, or a run record to replay: `irr_jax.cli.run_record`),
and every command that writes something leaves its run record beside it (OUT/command.json in a run directory):
the exact command line, the resolved config (every flag after defaults and the file), the summary it printed,
the package version, start and end times and the exit status, so every output says how it was made.
`irr-jax bench NAME` runs the benchmarks (`irr_jax.perf`).
"""

from __future__ import annotations

import datetime
import importlib
import json
import sys

from irr_jax.cli.commands import COMMANDS, Command
from irr_jax.cli.run_record import record_path, recording


def _usage() -> str:
    width = max(map(len, COMMANDS))
    rows = "\n".join(f"  {name:<{width}}  {c.summary}" for name, c in COMMANDS.items())
    return (f"usage: irr-jax COMMAND [ARGS] (irr-jax COMMAND --help for its flags; irr-jax --version)\n\n"
            f"commands:\n{rows}\n")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("irr-jax")
    except PackageNotFoundError:
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    """Dispatch `irr-jax COMMAND ARGS` to the command's module; returns its exit status."""
    from irr_jax.cli_support import pick_subcommand

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] in (["--version"], ["-V"]):
        print(f"irr-jax {_version()}")
        return 0
    picked = pick_subcommand(argv, COMMANDS, _usage(), "command")
    if isinstance(picked, int):
        return picked
    name, rest = picked
    cmd = COMMANDS[name]
    started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    module = importlib.import_module(cmd.module)
    prog, sys.argv[0] = sys.argv[0], f"irr-jax {name}"  # argparse's usage line names the command as typed
    with recording(name) as record:
        try:
            status = module.main(rest)
        except SystemExit as e:  # argparse: --help (0) and usage errors (2)
            status = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
        finally:
            sys.argv[0] = prog
    status = 0 if status is None else int(status)
    if record.config is not None and status != 2:  # parsed, not --help nor a usage error, and not refused: a
        # refusal wrote nothing, so it leaves no record either (nor replaces the record of a run already there)
        _write_record(cmd, record, ["irr-jax", name, *rest], started, status)
    return status


def _write_record(cmd: Command, record, command: list[str], started: str, status: int) -> None:
    """The run record beside the command's output (nothing when it wrote none, e.g. refused bad input)."""
    for dest, kind in cmd.record:
        path = record_path(record.config.get(dest), kind)
        if path is not None:
            break
    else:
        return
    doc = {"command": command, "irr_jax_version": _version(), "started": started,
           "finished": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"), "exit_status": status,
           "config": record.config, "config_file": record.config_file, "summary": record.summary}
    path.write_text(json.dumps(doc, indent=2, default=str) + "\n")


if __name__ == "__main__":
    sys.exit(main())
