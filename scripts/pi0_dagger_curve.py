"""Issue 14's data-efficiency curve for the shipped recipe: the DAgger pi_0 retrained from N demonstrations.

    python scripts/pi0_dagger_curve.py --data data/demos_dart --wrist-data data/demos_dart_wrist \
        --counts 25,50,100 --out runs/dagger_curve
    python scripts/pi0_dagger_curve.py ... --counts 25 --with-points docs/results/pi0_dagger_curve/curve.json
    python scripts/pi0_dagger_curve.py --data data/demos_dart2 --counts 50   # both views in one dataset
                                                                              # (irr-jax demos --camera both)

Each point runs the whole recipe of `assets/policies/visual_pi0_dagger` (docs/benchmarks.md, "Visual pi_0 with
DAgger") on the first N training episodes of the DART demos: round 0 (`irr-jax train-base`, 4,000 steps), three
DAgger rounds (`irr-jax relabel`: 147 rollouts each, beta 0.3 / 0.2 / 0.2, seeds 1-3, the policy's states labelled
by the operator's law; each round fine-tunes the last policy on the N demos and every relabelled file so far), then
the two fine-tunes with the gripper's L1 weighted 5x and 20x. The gradient steps and the relabelled rollouts are the
recipe's at every N, so only the demonstrations change. The labeller is the corrected one throughout (the 2 cm
release tolerance of `RelabelConfig`; the shipped round 1 trained on the first, 8 mm one). The held-out sessions
(--val-sessions) only pick each stage's checkpoint by L1: the last stage's policy is each point's pi_0, scored
alone on the 50 *validation* layouts (the evaluation layouts are for the shipped policy's one report). That score
is the one train-base gives every stage's selected policy, so the curve records each stage's as well.

Each stage is skipped when its output exists, so a stopped curve continues where it was (nothing is lost but the
stage that was running). Writes OUT/curve.json (per N: the rows each stage trained on, held-out L1, the validation
success with its Wilson interval and causes, each stage's wall clock) and OUT/curve.png.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import sys
import time

# (name, kind, flags): the shipped recipe's stages in order; each train stage after round 0 starts from the last
# policy and trains on the demos and every relabelled file so far
RECIPE = (
    ("d0", "train", ("--lr", "1e-3", "--steps", "4000")),
    ("r1", "relabel", ("--expert-fraction", "0.3", "--seed", "1")),
    ("d1", "train", ("--lr", "5e-4", "--steps", "2000")),
    ("r2", "relabel", ("--expert-fraction", "0.2", "--seed", "2")),
    ("d2", "train", ("--lr", "5e-4", "--steps", "2600")),
    ("r3", "relabel", ("--expert-fraction", "0.2", "--seed", "3")),
    ("d3", "train", ("--lr", "5e-4", "--steps", "3800")),
    ("d3g", "train", ("--lr", "5e-4", "--steps", "2300", "--gripper-weight", "5")),
    ("d3g20", "train", ("--lr", "5e-4", "--steps", "1600", "--gripper-weight", "20")),
)
COMMON = ("--encoder", "vit_cell96_p12_small", "--relative-perception", "--relative-control", "--control-noise",
          "0.007")


def _scaled(flags: tuple[str, ...], factor: float) -> list[str]:
    """The stage's flags with its gradient steps scaled by `factor` (a smoke run)."""
    out = list(flags)
    if "--steps" in out:
        i = out.index("--steps") + 1
        out[i] = str(max(1, round(int(out[i]) * factor)))
    return out


def stage_argv(kind: str, flags: list[str], out: pathlib.Path, prev: pathlib.Path | None, files: list[pathlib.Path],
               n: int, args) -> list[str]:
    """`irr-jax KIND ...` for one stage of the point with n demos."""
    if kind == "relabel":
        return ["relabel", "--policy", str(prev), "--out", str(out), "--episodes", str(args.rollouts), *flags]
    argv = ["train-base", "--data", args.data, "--out", str(out), "--max-episodes", str(n),
            "--val-sessions", args.val_sessions, "--seed", str(args.seed), *COMMON, *flags]
    if args.wrist_data:
        argv += ["--wrist-data", args.wrist_data]
    else:  # main() checked that --data holds the wrist view
        argv += ["--wrist"]
    if prev is not None:
        argv += ["--init", str(prev)]
    if files:
        argv += ["--relabelled", *map(str, files)]
    return argv


def run_point(n: int, args, dispatch) -> dict:
    root = pathlib.Path(args.out) / f"n{n}"
    root.mkdir(parents=True, exist_ok=True)
    prev, files, stages, summ = None, [], [], {}
    for name, kind, flags in RECIPE:
        out = root / (f"{name}.npz" if kind == "relabel" else name)
        done = out.exists() if kind == "relabel" else (out / "summary.json").exists()
        t0 = time.perf_counter()
        if not done:
            if out.exists():  # what a stopped stage left: it starts again from its inputs
                shutil.rmtree(out) if out.is_dir() else out.unlink()
            argv = stage_argv(kind, _scaled(flags, args.step_scale), out, prev, files, n, args)
            print(f"[n={n}] {name}: irr-jax {' '.join(argv)}", file=sys.stderr, flush=True)
            status = dispatch(argv)
            if status != 0:
                raise RuntimeError(f"n={n}, stage {name}: irr-jax {argv[0]} ended with exit {status}")
        row = {"stage": name, "wall_s": None if done else time.perf_counter() - t0, "skipped": done}
        if kind == "relabel":
            files.append(out)
        else:
            summ = json.loads((out / "summary.json").read_text())
            row.update(train_frames=summ.get("train_frames"), train_episodes=summ.get("train_episodes"),
                       best_val_l1=summ.get("best_val_l1"),
                       validation_successes=summ.get("validation_eval", {}).get("successes"))
            prev = out / "policy"
        stages.append(row)
    # train-base already scored its selected policy alone on the 50 validation layouts: the last stage's is the point's
    ev = summ.get("validation_eval")
    if ev is None:
        raise RuntimeError(f"n={n}: {prev.parent / 'summary.json'} has no validation_eval (train-base scores its "
                           "policy on the 50 validation layouts)")
    return {"demos": n, "policy": str(prev), "stages": stages,
            "validation": {k: ev.get(k) for k in ("successes", "episodes", "success_rate", "wilson95", "causes")}}


def plot(points: list[dict], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [p["demos"] for p in points]
    y = [p["validation"]["success_rate"] for p in points]
    lo = [p["validation"]["success_rate"] - p["validation"]["wilson95"][0] for p in points]
    hi = [p["validation"]["wilson95"][1] - p["validation"]["success_rate"] for p in points]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3)
    ax.set(xscale="log", xlabel="training demonstrations", ylabel="π0 success, 50 validation layouts",
           ylim=(0, 1), title="DAgger π0: success against demonstrations")
    ax.set_xticks(x, [str(v) for v in x])
    ax.set_xticks([], minor=True)  # the log axis's minor labels (3x10^1, ...) would crowd the points' own
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="the DART demos (irr-jax demos --perturb-rate 0.04)")
    ap.add_argument("--wrist-data", help="the same episodes by the wrist camera (the shipped pi_0 sees both); "
                    "without it --data must hold the wrist view too (irr-jax demos --camera both)")
    ap.add_argument("--counts", default="25,50,100", help="training episodes per point")
    ap.add_argument("--val-sessions", default="4")
    ap.add_argument("--rollouts", type=int, default=147, help="relabelled rollouts per DAgger round")
    ap.add_argument("--seed", type=int, default=0, help="the training seed")
    ap.add_argument("--step-scale", type=float, default=1.0, help="scales every stage's gradient steps (smoke runs)")
    ap.add_argument("--out", default="runs/dagger_curve")
    ap.add_argument("--with-points", action="append", default=[], metavar="CURVE_JSON", help="also the points of an "
                    "earlier curve.json of the same recipe (another session or machine) at counts not run here; "
                    "each keeps its source (repeat)")
    args = ap.parse_args(argv)
    try:
        counts = sorted({int(c) for c in args.counts.split(",")})
    except ValueError:
        print(f"error: --counts must be comma-separated integers, got {args.counts!r}", file=sys.stderr)
        return 2
    if not counts or counts[0] < 1 or args.rollouts < 1 or args.step_scale <= 0:
        print(f"error: counts >= 1, --rollouts >= 1 and --step-scale > 0 expected, got {counts}, {args.rollouts}, "
              f"{args.step_scale}", file=sys.stderr)
        return 2
    if not (pathlib.Path(args.data) / "meta" / "info.json").exists():
        print(f"error: --data {args.data}: no meta/info.json (a LeRobot-layout dataset: irr-jax demos)",
              file=sys.stderr)
        return 2
    from irr_jax.data.dataset import video_features
    from irr_jax.data.lerobot_format import camera_key

    cameras = video_features(json.loads((pathlib.Path(args.data) / "meta" / "info.json").read_text()))
    if not args.wrist_data and camera_key("wrist") not in cameras:
        print(f"error: the shipped recipe sees both cameras: give --wrist-data, or --data with the wrist view too "
              f"(irr-jax demos --camera both); {args.data} has {cameras}", file=sys.stderr)
        return 2
    recipe = {"recipe": [{"stage": s, "kind": k, "flags": list(f)} for s, k, f in RECIPE], "common": list(COMMON),
              "rollouts": args.rollouts, "seed": args.seed, "step_scale": args.step_scale}
    earlier = []
    for path in args.with_points:
        try:
            other = json.loads(pathlib.Path(path).read_text())
        except (OSError, ValueError) as e:
            print(f"error: --with-points {path}: {e}", file=sys.stderr)
            return 2
        differs = [k for k in recipe if other.get(k) != recipe[k]]
        if differs:
            print(f"error: --with-points {path}: another recipe ({', '.join(differs)} differ): its points are not "
                  "this curve's", file=sys.stderr)
            return 2
        earlier += [{**pt, "source": pt.get("source", str(path))} for pt in other.get("points", [])
                    if pt["demos"] not in counts and pt["demos"] not in {e["demos"] for e in earlier}]
    from irr_jax.cli.main import main as dispatch

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    points = []
    for n in counts:
        try:
            points.append(run_point(n, args, dispatch))
        except RuntimeError as e:  # the stage said why on stderr; what finished stays on disk
            print(f"error: {e}; the same command continues from the stages that finished", file=sys.stderr)
            return 1
        merged = sorted(points + earlier, key=lambda pt: pt["demos"])
        doc = {**recipe, "data": args.data, "wrist_data": args.wrist_data, "points": merged}
        (out / "curve.json").write_text(json.dumps(doc, indent=2) + "\n")  # after every point: nothing lost
        plot(merged, out / "curve.png")
    print(json.dumps(points, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
