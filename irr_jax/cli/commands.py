"""The commands of `irr-jax`: each one's module (its `main(argv) -> int`), summary and run-record place."""

from __future__ import annotations

import dataclasses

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
    "demos": Command("irr_jax.cli.demos", "collect demonstrations into the LeRobot layout"),
    "windows": Command("irr_jax.cli.windows", "export the demos' observation windows: all a bank needs",
                       PREFIX),
    "relabel": Command("irr_jax.cli.relabel", "DAgger: a visual pi_0's own states, labelled by the operator's law",
                       FILE),
    "pretrain": Command("irr_jax.cli.pretrain", "pretrain a visual backbone (masked image modelling) on rendered "
                        "scenes"),
    "probe": Command("irr_jax.cli.probe", "linear probes of what frozen encoders encode (cube, container, gripper)",
                     FILE),
    "train-base": Command("irr_jax.cli.train_base", "imitation-train the visual base policy pi_0 on demos"),
    "ship-policy": Command("irr_jax.cli.ship_policy", "ship a trained visual policy under assets/ with its README",
                           (("dest", "dir"),)),
    "random-phi": Command("irr_jax.cli.random_phi", "RQ1's control encoder: a policy's architecture, fresh weights"),
    "train-vip": Command("irr_jax.cli.train_vip", "train the VIP encoder: an external reward (RQ2 condition 4)"),
    "bank": Command("irr_jax.cli.bank", "reference bank of demo endpoints embedded by phi (eq. 2)",
                    PREFIX),
    "calibrate": Command("irr_jax.cli.calibrate",
                         "IRR's agreement with verified success; --calibrate: eta from labels (eq. 6)",
                         (("out", "file"), ("calibrate", "prefix"))),
    "train": Command("irr_jax.cli.train",
                     "train the residual SAC (oracle | geometric | irr | irr-decision | irr-calibrated | vip)"),
    "eval": Command("irr_jax.cli.evaluate", "evaluate a checkpointed residual with its base over seeds", FILE),
    "eval-base": Command("irr_jax.cli.eval_base", "evaluate a base policy alone on 50 fixed layouts", FILE),
    "layout-difficulty": Command("irr_jax.cli.layout_difficulty",
                                 "a base policy on several layout sets and seeds: layouts, seed or policy?"),
    "nearmiss": Command("irr_jax.cli.nearmiss", "RQ1's labelled near-miss windows, scored by IRR"),
    "ablation": Command("irr_jax.cli.ablation", "RQ1: the seed's ablations of IRR's detector on near-miss datasets"),
    "report": Command("irr_jax.cli.report", "RQ2 report: curves, agreement, gain vs the oracle"),
    "export": Command("irr_jax.cli.export", "export a residual for the robot's NumPy runtime"),
    "export-parity": Command("irr_jax.cli.export_parity",
                             "the exported runtime against the training code on closed-loop observations", FILE),
    "video": Command("irr_jax.cli.video", "render an episode to MP4 and PNG frame grids"),
    "bench": Command("irr_jax.cli.bench", "benchmarks: env | render | render-variants | reward | encoder | learner | "
                     "scaling | multiprocess", FILE),
}
