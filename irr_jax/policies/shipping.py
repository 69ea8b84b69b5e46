"""Shipping a trained visual policy as a checkpoint under `assets/`, and RQ1's control encoder.

- `ship_policy`: copy a training run's policy (policy.json + policy.safetensors, verified by `VisualPolicy.load`)
  to a destination and write the README beside it: the training command, seed, data, selected epoch and validation
  loss (from policy.json), the weights' SHA-256, phi's spec, the run's validation result and, if given, the one
  evaluation-layout report.
- `random_init_copy`: a visual policy of a trained one's architecture and normalization with freshly initialized
  weights (`VisualPolicy.init_params`). Whatever the trained phi separates beyond this one is what imitation taught
  its encoder (the seed's claim that the policy's own encoder is the right feature space). It acts at random; only
  its encoder is meant to be used.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
import shutil

import jax

from irr_jax.policies.visual import VisualPolicy, default_checkpoint

SHIP_COMMAND = "irr-jax ship-policy"


def _result(ev: dict) -> str:
    lo, hi = ev["wilson95"]
    causes = ", ".join(f"{k} {v}" for k, v in ev["causes"].items() if v)
    return (f"{ev['successes']}/{ev['episodes']} = {100 * ev['success_rate']:.0f} % (Wilson {100 * lo:.1f}–"
            f"{100 * hi:.1f} %; {causes})")


def ship_policy(run: str | pathlib.Path, dest: str | pathlib.Path | None = None,
                evaluation: dict | None = None, note: str = "") -> dict:
    """Copy RUN/policy to DEST (default: the embedded default checkpoint) with its README; returns what was shipped.

    `run` is a training run directory (`irr-jax train-base --out RUN`: RUN/policy and RUN/summary.json);
    `evaluation` the report of its one evaluation-layout run (`irr-jax eval-base`), if any."""
    run = pathlib.Path(run)
    dest = pathlib.Path(dest) if dest is not None else default_checkpoint()
    for need in (run / "policy", run / "summary.json"):
        if not need.exists():
            raise FileNotFoundError(f"{need}: not there; --run must be a training run directory "
                                    "(irr-jax train-base --out RUN writes RUN/policy and RUN/summary.json)")
    if evaluation is not None:
        missing = [k for k in ("successes", "episodes", "success_rate", "wilson95", "causes") if k not in evaluation]
        if missing:
            raise ValueError(f"the evaluation report lacks {', '.join(missing)}: expected irr-jax eval-base's JSON")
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
        f"`{SHIP_COMMAND} --run {run}{dest_flag}`",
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
    if evaluation is not None:
        lines.append(f"- 50 evaluation layouts (reported once): {_result(evaluation)}")
    lines += ["", f"The demonstrations: `irr-jax demos --out {m['trained_on']}` with the seed its "
              "meta/info.json records (the default collection is seed 0).",
              "", f"Load it with `VisualPolicy.load(\"{shown}\")`; `irr-jax eval-base --policy visual"
              f"{dest_flag.replace('--dest', '--checkpoint')}` evaluates it. `load` checks the SHA-256 above "
              "and phi's weights hash."]
    if policy.config.wrist:
        lines.insert(-2, "It sees the wrist camera too: the wrist frames were the same episodes recorded by the "
                     "wrist camera (`irr-jax demos --camera wrist` with the same seed), paired by `--wrist-data`.")
    if note:
        lines += ["", note]
    (dest / "README.md").write_text("\n".join(lines) + "\n")
    return {"dest": str(dest), "weights_sha256": digest, "spec": spec.__dict__}


def random_init_copy(trained: VisualPolicy, key: jax.Array) -> VisualPolicy:
    """`trained`'s config and normalization with weights freshly drawn from `key` (RQ1's control encoder)."""
    return VisualPolicy(trained.config, VisualPolicy.init_params(trained.config, key), trained.norm)
