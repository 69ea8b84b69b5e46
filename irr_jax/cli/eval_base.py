"""`irr-jax eval-base`: the command line of `irr_jax.evaluation`, the library that does the work: the evaluation
protocol: N fixed layouts, success with a 95 % Wilson interval, termination-cause counts."""

from __future__ import annotations

import argparse
import json
import sys

from irr_jax.envs import make
from irr_jax.envs.layouts import SPLITS
from irr_jax.evaluation import evaluate, summary_text
from irr_jax.policies import POLICIES

DESCRIPTION = (  # the library's own summary: what --help says first
    'The evaluation protocol: N fixed layouts, success with a 95 % Wilson interval, termination-cause '
    'counts.')


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import emit_summary

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--policy", default="imperfect", choices=sorted(POLICIES) + ["visual"],
                    help="base policy: a scripted one (privileged poses; imperfect: the paper's 56 %% regime) or the "
                    "imitation-trained visual pi_0 (the shipped DAgger one: 56.5 %% on the 200 evaluation layouts "
                    "at the fixed start, 43.5 %% with a perturbed start: docs/benchmarks.md)")
    ap.add_argument("--checkpoint", help="visual policy directory (default: assets/policies/visual_pi0_dagger, the "
                    "project's trained checkpoint)")
    ap.add_argument("--task", default="cube_to_container", help="the env (task) evaluated")
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"], help="physics: MuJoCo C or MJX")
    ap.add_argument("--seed", type=int, default=0, help="the base's noise (none for a deterministic pi_0 at the "
                    "fixed start: every seed gives the same episodes)")
    ap.add_argument("--split", default="evaluation", choices=sorted(SPLITS),
                    help="which fixed layout set: evaluation (50) or evaluation200 (200) report a final policy once; "
                    "validation (50) and validation100 (100) are for tuning and selection")
    ap.add_argument("--execute", type=int, default=2, help="actions executed per chunk (OFT: 2 of 5)")
    ap.add_argument("--out", help="also write the JSON summary here")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "eval-base")
    if refused_output(args.out, args.overwrite, "file", "an evaluation"):
        return 2
    if args.policy == "visual":  # the imitation-trained pi_0: the env renders at its encoder's resolution
        from irr_jax.policies.base_choice import SHIPPED
        from irr_jax.policies.visual import VisualPolicy, default_checkpoint

        try:
            policy = VisualPolicy.load(args.checkpoint or default_checkpoint())
        except (FileNotFoundError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        env = make(args.task, backend=args.backend, **policy.env_overrides)
        checkpoint = {"path": str(args.checkpoint or SHIPPED),
                      "weights_sha256": policy.meta["weights_sha256"],
                      "phi": policy.meta["phi"]["spec"]["encoder"] + "@" + policy.meta["phi"]["encoder_params_hash"]}
    else:
        policy, env, checkpoint = POLICIES[args.policy], None, None
    try:
        summary = evaluate(policy, args.task, args.backend, args.seed, execute=args.execute, split=args.split,
                           env=env)
    except (ValueError, FileNotFoundError, NotImplementedError) as e:  # an unknown task, a bad --execute
        print(f"error: {e}", file=sys.stderr)
        return 2
    summary["policy"] = args.policy
    if checkpoint:
        summary["checkpoint"] = checkpoint
    if args.out:
        with open(args.out, "w") as f:
            f.write(json.dumps(summary, indent=2) + "\n")
    emit_summary(summary, table=summary_text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
