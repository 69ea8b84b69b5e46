"""`irr-jax layout-difficulty`: the command line of `irr_jax.benchmarks.layout_difficulty`, the library that does the
work: a base policy on several fixed layout sets, several seeds each, and whether a low score is the layouts, the
seed or the policy.

    irr-jax layout-difficulty --policy visual --splits evaluation,validation,evaluation200,validation100 \
        --seeds 0,1,2 --out runs/difficulty

OUT/runs.json grows after each (split, seed) evaluation (a stopped command keeps what it measured; `--resume`
skips what is there); OUT/report.json is the report.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from irr_jax.envs.layouts import SPLITS

DESCRIPTION = ("A base policy on several fixed layout sets and seeds: whether a low score is the layouts, the seed or "
               "the policy.")


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import clear_run_outputs, guard_run_folder
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import emit_summary, int_list, split_names
    from irr_jax.policies import POLICIES

    ap = argparse.ArgumentParser(description=DESCRIPTION, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--policy", default="visual", choices=sorted(POLICIES) + ["visual"],
                    help="base policy: the visual pi_0 or a scripted one (privileged poses)")
    ap.add_argument("--checkpoint", help="visual policy directory (default: the shipped pi_0)")
    ap.add_argument("--splits", default="evaluation,validation,evaluation200,validation100",
                    help=f"comma-separated layout sets, of {sorted(SPLITS)}")
    ap.add_argument("--reference", default="evaluation", help="the split whose low score is examined")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (home-pose noise, scene draws)")
    ap.add_argument("--reported-seed", type=int, default=0, help="the seed of the reference's reported count")
    ap.add_argument("--home-noise", type=float, default=0.0, help="rad: uniform joint noise of the start pose per "
                    "seed (0: the protocol's fixed start, where a deterministic policy gives one outcome per layout "
                    "whatever the seed)")
    ap.add_argument("--against", help="another layout-difficulty OUT (e.g. the fixed-start one): each split's outcomes "
                    "compared layout by layout with this run's seeds (start sensitivity)")
    ap.add_argument("--task", default="cube_to_container", help="the env (task) evaluated")
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"], help="physics: MuJoCo C or MJX")
    ap.add_argument("--out", required=True, help="output directory (runs.json, report.json)")
    ap.add_argument("--resume", action="store_true", help="keep the (split, seed) runs already in OUT/runs.json")
    ap.add_argument("--overwrite", action="store_true", help="replace what OUT holds already (default: refuse a "
                    "folder that is not empty, unless --resume of the run in it)")
    args = parse_args(ap, argv, "layout-difficulty")
    try:
        splits = list(split_names(args.splits, "--splits"))
        seeds = list(int_list(args.seeds, "--seeds", nonempty=True))
        if args.reference not in splits:
            raise ValueError(f"--reference {args.reference!r} is not among --splits {splits}")
        out = pathlib.Path(args.out)
        runs_path = out / "runs.json"
        guard_run_folder(out, args.overwrite, args.resume, marker="runs.json")  # another run, or nothing to resume
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    from irr_jax.benchmarks.layout_difficulty import difficulty_report, outcome_runs, runs_from_record
    from irr_jax.envs import make
    from irr_jax.envs.assets import load_layouts
    from irr_jax.progress import progress_bar

    if args.policy == "visual":
        from irr_jax.policies.visual import VisualPolicy, default_checkpoint

        try:
            policy = VisualPolicy.load(args.checkpoint or default_checkpoint())
        except (FileNotFoundError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        env = make(args.task, backend=args.backend, home_noise=args.home_noise, **policy.env_overrides)
    else:
        policy, env = POLICIES[args.policy], make(args.task, backend=args.backend, home_noise=args.home_noise)
    if args.overwrite:
        clear_run_outputs(out, ("runs.json", "report.json", "command.json"))
    out.mkdir(parents=True, exist_ok=True)
    done = json.loads(runs_path.read_text()) if runs_path.exists() else {}
    todo = sum(str(k) not in done.get(sp, {}) for sp in splits for k in seeds)
    bar = progress_bar(total=todo, unit="evaluation")

    def saved(split, seed, record):  # nothing measured is lost when the command stops
        runs_path.write_text(json.dumps(record, indent=1) + "\n")
        bar(1)

    runs = runs_from_record(outcome_runs(policy, env, splits, seeds, done=done, on_run=saved), splits, seeds)
    bar(None)
    report = difficulty_report(runs, {s: load_layouts(args.task, s) for s in splits}, reference=args.reference,
                               reported_seed=args.reported_seed)
    if args.against:
        from irr_jax.benchmarks.layout_difficulty import start_sensitivity

        fixed = runs_from_record(json.loads((pathlib.Path(args.against) / "runs.json").read_text()))
        report["against"] = {"run": str(args.against), "splits": start_sensitivity(fixed, runs)}
    report.update({"policy": args.policy, "checkpoint": str(args.checkpoint or "shipped"), "task": args.task,
                   "backend": args.backend, "home_noise_rad": args.home_noise})
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    emit_summary(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
