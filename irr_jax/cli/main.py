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

import dataclasses
import datetime
import importlib
import json
import sys

from irr_jax.cli.run_record import record_path, recording

DIR = (("out", "dir"),)  # the run record's place: (flag dest, kind) candidates, first that names an output wins
PREFIX = (("out", "prefix"),)
FILE = (("out", "file"),)


@dataclasses.dataclass(frozen=True)
class Command:
    module: str  # the module whose main(argv) -> int runs the command
    summary: str
    record: tuple[tuple[str, str], ...] = DIR  # where the run record goes (`run_record.record_path`)


COMMANDS: dict[str, Command] = {
    "run": Command("irr_jax.cli.run", "the main job: demo bank, residual trained with positive-only IRR, report"),
    "demos": Command("irr_jax.data.collect", "collect demonstrations into the LeRobot layout"),
    "windows": Command("irr_jax.data.window_export", "export the demos' observation windows: all a bank needs",
                       PREFIX),
    "relabel": Command("irr_jax.data.relabel", "DAgger: a visual pi_0's own states, labelled by the operator's law",
                       FILE),
    "train-base": Command("irr_jax.policies.train", "imitation-train the visual base policy pi_0 on demos"),
    "train-vip": Command("irr_jax.external.train_vip", "train the VIP encoder: an external reward (RQ2 condition 4)"),
    "bank": Command("irr_jax.rewards.demo_bank", "reference bank of demo endpoints embedded by phi (eq. 2)",
                    PREFIX),
    "calibrate": Command("irr_jax.experiments.agreement",
                         "IRR's agreement with verified success; --calibrate: eta from labels (eq. 6)",
                         (("out", "file"), ("calibrate", "prefix"))),
    "train": Command("irr_jax.cli.train",
                     "train the residual SAC (oracle | geometric | irr | irr-decision | irr-calibrated | vip)"),
    "eval": Command("irr_jax.cli.evaluate", "evaluate a checkpointed residual with its base over seeds", FILE),
    "eval-base": Command("irr_jax.evaluation", "evaluate a base policy alone on 50 fixed layouts", FILE),
    "nearmiss": Command("irr_jax.cli.nearmiss", "RQ1's labelled near-miss windows, scored by IRR"),
    "ablation": Command("irr_jax.cli.ablation", "RQ1: the seed's ablations of IRR's detector on near-miss datasets"),
    "report": Command("irr_jax.experiments.rq2_report", "RQ2 report: curves, agreement, gain vs the oracle"),
    "export": Command("irr_jax.export", "export a residual for the robot's NumPy runtime"),
    "export-parity": Command("irr_jax.experiments.export_parity",
                             "the exported runtime against the training code on closed-loop observations", FILE),
    "video": Command("irr_jax.cli.video", "render an episode to MP4 and PNG frame grids"),
    "bench": Command("irr_jax.perf.bench", "benchmarks: env | render | render-variants | reward | encoder | learner",
                     FILE),
}


def _usage() -> str:
    width = max(map(len, COMMANDS))
    rows = "\n".join(f"  {name:<{width}}  {c.summary}" for name, c in COMMANDS.items())
    return f"usage: irr-jax COMMAND [ARGS] (irr-jax COMMAND --help for its flags)\n\ncommands:\n{rows}\n"


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("irr-jax")
    except PackageNotFoundError:
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    """Dispatch `irr-jax COMMAND ARGS` to the command's module; returns its exit status."""
    from irr_jax.cli_support import pick_subcommand

    picked = pick_subcommand(list(sys.argv[1:] if argv is None else argv), COMMANDS, _usage(), "command")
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
    if record.config is not None:  # parsed: not --help, not a usage error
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
