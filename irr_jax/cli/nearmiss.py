"""`irr-jax nearmiss`: RQ1's near-miss benchmark from the command line (the library: `irr_jax.benchmarks.nearmiss`).

    irr-jax nearmiss --out data/nm --per-category 100                                   # generate and write
    irr-jax nearmiss --out data/nm_wrist --camera wrist --sitting 5                     # another view, a new sitting
    irr-jax nearmiss --from data/nm --from data/nm_wrist --out runs/nm --policy P \
        --bank old=runs/banks/third_g4 --bank wrist=runs/banks/wrist_max --report docs/results/nm   # one table
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

from irr_jax.benchmarks.nearmiss import (
    CATEGORIES,
    NearMissConfig,
    dataset_camera,
    generate,
    read_dataset,
    score_views,
    summarize,
    write_dataset,
)
from irr_jax.envs.config import CAMERAS
from irr_jax.envs.randomize_config import SHIFTS


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import run_json

    ap = argparse.ArgumentParser(description="RQ1's near-miss benchmark: labelled terminal windows from scripted "
                                 "executions with controlled deviations, scored by IRR")
    ap.add_argument("--out", required=True, help="dataset directory (LeRobot layout); OUT/summary.json beside "
                    "(with --from: the directory of summary.json alone)")
    ap.add_argument("--from", dest="source", action="append", default=[], help="score an existing benchmark "
                    "dataset (written by this command; repeat with one per camera, the same episodes: each bank is "
                    "scored on the view its endpoints were seen by, all in one table) "
                    "instead of generating one; the generation flags are then ignored")
    ap.add_argument("--per-category", type=int, default=NearMissConfig.per_category, help="windows per category")
    ap.add_argument("--size", action="append", default=[], metavar="CATEGORY=N", help="windows of one category "
                    "instead of --per-category (repeat), e.g. correct=200 for more successes")
    ap.add_argument("--categories", default=",".join(CATEGORIES), help="comma-separated categories to generate")
    ap.add_argument("--image-size", type=int, default=NearMissConfig.image_size, help="px, square")
    ap.add_argument("--seed", type=int, default=NearMissConfig.seed, help="layouts and perturbations")
    ap.add_argument("--shift", default="none", choices=list(SHIFTS), help="RQ4: every window under this appearance "
                    "shift (light, camera pose, colours; per window), the physics and labels unchanged")
    ap.add_argument("--sitting", type=int, default=NearMissConfig.sitting, help="render every window in the scene "
                    "of demo-collection sitting N (light, camera jitter, colours of `irr-jax demos`' session N, "
                    "default seed): 4 is the demos' held-out sitting, 5 and up sittings no demo was recorded in; "
                    "-1: the cell's default scene")
    ap.add_argument("--camera", default="third_person", choices=CAMERAS, help="the camera that sees the windows: "
                    "the policy's third-person view or the wrist camera (a second view; score it with a bank of "
                    "wrist-camera demos)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    ap.add_argument("--policy", help="score with IRR: the visual policy whose frozen encoder is phi")
    ap.add_argument("--bank", action="append", default=[], help="NAME=PATH of a bank with tau and eta (repeat)")
    ap.add_argument("--k", type=int, default=5, help="neighbours of eq. 3")
    ap.add_argument("--ablation-inputs", help="also write the reward ablation's input (.npz; "
                    "scripts/reward_ablation.py --data) for phi's poolings, with --demos")
    ap.add_argument("--demos", help="--ablation-inputs: the demos whose successful endpoints form each bank")
    ap.add_argument("--poolings", default="mean,grid2x2,grid4x4,grid2x2+4x4",
                    help="--ablation-inputs: comma-separated poolings of phi (one feature variant each)")
    ap.add_argument("--reward-head", metavar="POOLING", help="also fit and judge a logistic RewardHead on phi's "
                    "embeddings (this pooling) on half of the windows, labelled: irr_jax.benchmarks.head_detector")
    ap.add_argument("--report", metavar="DIR", help="also write the report there (report.md, fpr_bars.png, roc.png, "
                    "grid.png: irr_jax.benchmarks.report); needs --policy and --bank")
    ap.add_argument("--vip", help="also score with the external VIP reward (a VIP encoder directory: irr-jax "
                    "train-vip): irr_jax.benchmarks.vip_detector")
    ap.add_argument("--vip-demos", help="--vip: the demos whose successful endpoints set its positive-only eta")
    ap.add_argument("--vip-acceptance", type=float, default=0.9, help="--vip: share of those endpoints accepted")
    ap.add_argument("--layout-shift", type=float, default=0.0, help="RQ4: m; > 0 places the cube or the container "
                    "outside the training layout region, within this margin of it")
    args = parse_args(ap, argv, "nearmiss")

    def run() -> dict:
        sizes = []
        for item in args.size:
            name, _, n = item.partition("=")
            if not n.isdigit():
                raise ValueError(f"--size must be CATEGORY=N with N a whole number, got {item!r}")
            sizes.append((name, int(n)))
        cfg = NearMissConfig(per_category=args.per_category, categories=tuple(args.categories.split(",")),
                             sizes=tuple(sizes),
                             image_size=args.image_size, seed=args.seed, shift=args.shift, camera=args.camera,
                             sitting=args.sitting,
                             layout_shift_m=args.layout_shift).validate()
        if args.report and not (args.policy and args.bank):
            raise ValueError("--report needs --policy and --bank (it reports IRR's scores)")
        if args.vip and not args.vip_demos:
            raise ValueError("--vip needs --vip-demos (the demos whose successful endpoints set its eta)")
        if args.ablation_inputs and not (args.demos and args.policy):
            raise ValueError("--ablation-inputs needs --policy (phi) and --demos (the banks' demonstrations)")
        t0 = time.perf_counter()
        if args.source:
            if not (args.policy or args.vip):
                raise ValueError("--from scores an existing dataset: it needs --policy and --bank, or --vip")
            if any(pathlib.Path(args.out).resolve() == pathlib.Path(p).resolve() for p in args.source):
                raise ValueError(f"--out {args.out} is the --from dataset: its summary.json (the generation's) "
                                 "would be overwritten; give another directory")
            views = {}
            for path in args.source:
                if (cam := dataset_camera(path)) in views:
                    raise ValueError(f"two --from datasets were rendered by the {cam} camera; give one per camera")
                views[cam] = read_dataset(path, cfg.categories if args.categories != ",".join(CATEGORIES) else None)
            windows = next(iter(views.values()))
            pathlib.Path(args.out).mkdir(parents=True, exist_ok=True)
            summary = {"source": args.source[0] if len(args.source) == 1 else args.source,
                       "categories": summarize(windows), "read_s": time.perf_counter() - t0}
        else:
            windows = generate(cfg)
            views = {cfg.camera: windows}
            t_gen = time.perf_counter() - t0
            write_dataset(windows, cfg, args.out, overwrite=args.overwrite)
            summary = {"config": dataclasses.asdict(cfg), "categories": summarize(windows), "generate_s": t_gen}
        if args.policy:
            from irr_jax.policies.visual import VisualPolicy
            from irr_jax.rewards import ReferenceBank

            t1 = time.perf_counter()
            banks = {b.split("=", 1)[0]: ReferenceBank.load(b.split("=", 1)[1]) for b in args.bank}
            if not banks:
                raise ValueError("--policy needs at least one --bank NAME=PATH")
            phi = VisualPolicy.load(args.policy)  # one object: its jitted embeddings compile once
            scores: dict = {}
            summary["irr"] = score_views(views, phi, banks, {b.split("=", 1)[0]: b.split("=", 1)[1] for b in args.bank},
                                         args.k, scores_out=scores)
            summary["irr"]["policy"], summary["irr"]["banks"] = args.policy, args.bank
            summary["score_s"] = time.perf_counter() - t1
            if args.reward_head:
                from irr_jax.benchmarks.head_detector import reward_head_detector

                summary["reward_head"] = reward_head_detector(windows, phi, args.reward_head, seed=args.seed)
            if args.ablation_inputs:
                from irr_jax.benchmarks.ablation_inputs import ablation_inputs, write_ablation_inputs
                from irr_jax.data.window_export import load_demos

                arrays = ablation_inputs(windows, phi, load_demos(args.demos),
                                         tuple(p for p in args.poolings.split(",") if p))
                summary["ablation_inputs"] = str(write_ablation_inputs(arrays, args.ablation_inputs))
        if args.vip:
            from irr_jax.benchmarks.vip_detector import positive_only_eta, score_vip
            from irr_jax.data.window_export import load_demos
            from irr_jax.external.vip import VIPEncoder

            t2, vip = time.perf_counter(), VIPEncoder.load(args.vip)
            eta = positive_only_eta(vip, load_demos(args.vip_demos), args.vip_acceptance)
            summary["vip"] = {**score_vip(windows, vip, eta["eta"]), "encoder": args.vip, "positive_only": eta}
            summary["vip_s"] = time.perf_counter() - t2
        if args.report:
            from irr_jax.benchmarks.report import write_report

            command = "irr-jax nearmiss " + " ".join(sys.argv[1:] if argv is None else argv)
            summary["report"] = str(write_report(windows, summary["irr"], scores, args.report, command=command))
        summary["total_s"] = time.perf_counter() - t0
        (pathlib.Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
