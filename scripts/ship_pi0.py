"""Ship a trained visual policy as the embedded default: copy it to assets/policies/visual_pi0 with a README.

    python scripts/ship_pi0.py --run runs/pi0_act10 [--evaluation runs/pi0_act10/evaluation.json]

Copies RUN/policy (policy.json + policy.safetensors, verified by `VisualPolicy.load`) and writes README.md beside
it: the training command, seed, data, epoch and validation loss (from policy.json), the weights' SHA-256 and phi's
spec, the validation result of RUN/summary.json and, if given, the one evaluation-layout report.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
import shutil
import sys

from irr_jax.policies.visual import VisualPolicy, default_checkpoint


def _result(ev: dict) -> str:
    lo, hi = ev["wilson95"]
    causes = ", ".join(f"{k} {v}" for k, v in ev["causes"].items() if v)
    return (f"{ev['successes']}/{ev['episodes']} = {100 * ev['success_rate']:.0f} % (Wilson {100 * lo:.1f}–"
            f"{100 * hi:.1f} %; {causes})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="a training run directory (OUT of irr_jax.imitation.train)")
    ap.add_argument("--evaluation", help="JSON of the one evaluation-layout run (irr-jax eval-base)")
    ap.add_argument("--dest", default=str(default_checkpoint()))
    ap.add_argument("--note", default="", help="a paragraph for the README: what this checkpoint is for")
    args = ap.parse_args(argv)
    run, dest = pathlib.Path(args.run), pathlib.Path(args.dest)
    policy = VisualPolicy.load(run / "policy")  # refuses a tampered or incomplete checkpoint
    summary = json.loads((run / "summary.json").read_text())
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("policy.json", "policy.safetensors"):
        shutil.copyfile(run / "policy" / name, dest / name)
    digest = hashlib.sha256((dest / "policy.safetensors").read_bytes()).hexdigest()
    m, spec = policy.meta, policy.embedding_spec()
    default = dest.resolve() == default_checkpoint().resolve()
    title = "embedded default" if default else "a second checkpoint, not the default"
    root = default_checkpoint().parents[2]  # the project: the README names the checkpoint relative to it
    shown = dest.resolve().relative_to(root) if dest.resolve().is_relative_to(root) else dest
    dest_flag = "" if default else f" --dest {shown}"
    lines = [
        f"# π0: the imitation-trained visual base policy of the simulated cell ({title})", "",
        f"- made by: `{m['command']}` (training seed {m['train_config']['seed']}), then "
        f"`python scripts/ship_pi0.py --run {args.run}{dest_flag}`",
        f"- data: {summary['train_episodes']} training demonstrations ({summary['train_frames']} frames), "
        f"{summary['val_episodes']} held out (sessions {m['train_config']['val_sessions']}) for the validation loss",
        f"- selected: epoch {m['epoch']} of {summary['epochs']} by held-out L1 {m['val_l1']:.4f}; "
        f"{summary['train_wall_s']:.0f} s of training",
        f"- weights sha256: {digest}",
        f"- size: {(dest / 'policy.safetensors').stat().st_size / 1e6:.1f} MB",
        f"- phi: `{spec.encoder}` at {spec.image_size} px, weights hash {spec.weights_hash}, pooling {spec.pooling}, "
        f"d = {spec.dim}, preprocessing {spec.preprocessing}",
        f"- config: `{policy.config}`",
    ]
    if "validation_eval" in summary:
        lines.append(f"- 50 validation layouts: {_result(summary['validation_eval'])}")
    if args.evaluation:
        report = json.loads(pathlib.Path(args.evaluation).read_text())
        lines.append(f"- 50 evaluation layouts (reported once): {_result(report)}")
    lines += ["", f"The demonstrations: `irr-jax demos --out {m['trained_on']}` with the seed its "
              "meta/info.json records (the default collection is seed 0).",
              "", f"Load it with `VisualPolicy.load(\"{shown}\")`; `irr-jax eval-base --policy visual"
              f"{dest_flag.replace('--dest', '--checkpoint')}` evaluates it. `load` checks the SHA-256 above "
              "and phi's weights hash."]
    if policy.config.wrist:
        lines.insert(-2, "It sees the wrist camera too: the wrist frames were the same episodes recorded by the "
                     "wrist camera (`irr-jax demos --camera wrist` with the same seed), paired by `--wrist-data`.")
    if args.note:
        lines += ["", args.note]
    (dest / "README.md").write_text("\n".join(lines) + "\n")
    print(json.dumps({"dest": str(dest), "weights_sha256": digest, "spec": spec.__dict__}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
