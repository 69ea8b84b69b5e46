"""RQ4's task identity on a new task: how many new demonstrations a bank needs, against the old bank zero-shot.

    python scripts/new_task_bank_curve.py --windows data/nearmiss100_t3 --demos data/demos_t3 \\
        --old-bank runs/banks/pi0_g4_po --policy assets/policies/visual_pi0 --counts 5,10,20,40,80 \\
        --out docs/results/task3_bank_curve.json

The near-miss windows of the new task (`irr-jax nearmiss --categories correct_fixture,...`) are scored by IRR
(`irr_jax.benchmarks.nearmiss.score_irr`, positive-only eta, no labels) twice over:
- zero-shot: each window taken as the old task's (task id 0) and scored against the old bank, whose endpoints are
  the container's — what the reward gives a new task before anyone demonstrates it;
- a new bank: the old demonstrations plus N of the new task's, taken from its bank sessions in turn
  (`irr_jax.data.concat.SelectDemos`, interleaved: tau leaves each session out; `build_demo_bank` with the bank
  defaults but eta from the bank's own successes, each without its own endpoint, as the old bank's), for each N.
Prints one JSON object (also --out): per variant, per category, accepted windows, FPR and sensitivity.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", required=True, help="the new task's near-miss dataset (irr-jax nearmiss --out)")
    ap.add_argument("--demos", required=True, help="the new task's demonstrations (irr-jax demos --out)")
    ap.add_argument("--old-demos", action="append", required=True, help="the old bank's demonstrations (repeat)")
    ap.add_argument("--old-bank", required=True, help="a bank without the new task (zero-shot, as task 0)")
    ap.add_argument("--policy", required=True, help="the visual policy whose frozen encoder is phi")
    ap.add_argument("--counts", default="10,20,40,80", help="comma-separated numbers of new demonstrations "
                    "(each > k = 5: tau needs more endpoints than neighbours)")
    ap.add_argument("--pooling", default="grid4x4")
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args(argv)

    from irr_jax.benchmarks.nearmiss import read_dataset, score_irr
    from irr_jax.data.concat import ConcatDemos, SelectDemos
    from irr_jax.data.window_export import load_demos
    from irr_jax.policies.visual import VisualPolicy
    from irr_jax.rewards import ReferenceBank
    from irr_jax.rewards.demo_bank import DemoBankConfig, build_demo_bank

    counts = [int(c) for c in args.counts.split(",") if c]
    if not counts or min(counts) < 1:
        raise SystemExit(f"--counts must be positive integers, got {args.counts!r}")
    t0 = time.perf_counter()
    windows = read_dataset(args.windows)
    phi = VisualPolicy.load(args.policy)
    demos = load_demos(args.demos)
    old = [load_demos(d) for d in args.old_demos]
    out = {"windows": args.windows, "demos": args.demos, "policy": args.policy, "pooling": args.pooling,
           "variants": {}}

    def table(score: dict) -> dict:
        rows = {}
        for c, row in score["categories"].items():
            b = row["bank"]
            rows[c] = {"windows": row["windows"], "successes": row["successes"], "accepted": b["accepted"],
                       "fpr": b["fpr"], "fpr_wilson95": b["fpr_wilson95"], "sensitivity": b["sensitivity"],
                       "eta": b["eta"], "r_T_median": b["r_T_median"]}
        return {"categories": rows, "auc": score["bank_auc"]}

    as_old = {c: {**w, "task_id": np.zeros_like(w["task_id"])} for c, w in windows.items()}
    out["variants"]["zero_shot_old_bank"] = table(score_irr(as_old, phi, {"bank": ReferenceBank.load(args.old_bank)}))
    cfg = dataclasses.replace(DemoBankConfig(), pooling=args.pooling, eta_leave_out="episode")
    for n in counts:
        t1 = time.perf_counter()
        new = SelectDemos(demos, first=n, also_sessions=cfg.holdout_sessions, interleave=True)
        bank, report = build_demo_bank(ConcatDemos([*old, new]), phi, cfg)
        row = table(score_irr(windows, phi, {"bank": bank}))
        row["bank_endpoints"] = {t: r.get("bank_endpoints") for t, r in report.get("tasks", {}).items()}
        row["build_and_score_s"] = time.perf_counter() - t1
        out["variants"][f"new_bank_{n}"] = row
        print(f"N={n}: " + ", ".join(f"{c} {r['accepted']}/{r['windows']}" for c, r in row["categories"].items()),
              file=sys.stderr, flush=True)
    out["total_s"] = time.perf_counter() - t0
    text = json.dumps(out, indent=2)
    if args.out:
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.out).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
