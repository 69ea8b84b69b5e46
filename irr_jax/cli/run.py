"""The main job: IRR end to end on the embedded default, from the demos' endpoints to a measured gain and a report.

    irr-jax run                                    # CPU scale: about 14 min on a 2-core CPU
    irr-jax run --scale full --out runs/main_full  # MJX, 1024 envs: for a GPU (not yet run on one)
    irr-jax run --resume                           # continue a stopped run (Ctrl-C checkpoints first)

Stages, each into the run directory (default runs/main):
1. bank/: eq. 2's reference bank of the shipped demonstrations' successful endpoints
   (assets/demos/pi0_windows: 245 simulated teleoperation demos, 5 sessions), embedded by phi, the frozen encoder
   of the shipped visual base policy (assets/policies/visual_pi0), 4x4 grid pooling; tau from other sessions'
   endpoints, eta positive-only from the bank's own successes (no failure label anywhere: `irr-jax bank`);
   --proprio-gate gripper.width adds the gate on the successful demo windows' gripper range (off by default).
2. train/: the residual SAC over the imperfect scripted base with r_T = eq. 5's graded score (--reward irr; over 3
   learner seeds at 320 k env steps it gained 0.94 of the oracle's on validation against 0.47 for eq. 6's decision,
   --reward irr-decision: docs/benchmarks.md), the simulator's object poses as the residual's
   features (sim-only, privileged: the fast setting; `irr-jax train --features image` is the exportable one),
   selected on the 50 validation layouts; the base alone and the selected combined controller reported once on the
   50 evaluation layouts (`irr-jax train`).
3. report/: learning curves (verified success on validation and the training episodes' mean IRR reward against
   env steps and wall clock), eq. 6's agreement with verified success (`irr-jax report`).
Prints a table on stderr (base vs combined controller, Wilson 95 %, the gain, each stage's wall clock) and, when
standard output is not a terminal (or IRR_JAX_JSON=1), the summary as JSON on it (always in OUT/summary.json).
Verified success (the simulator's judgement) is measured for the report and never enters training.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import pathlib
import sys
import time

from irr_jax.cli_support import BAD_INPUT, name_list, wants_json
from irr_jax.stats import p_text

ASSETS = pathlib.Path(__file__).resolve().parents[2] / "assets"
if not ASSETS.exists():  # installed as a wheel: assets shipped inside the package
    ASSETS = pathlib.Path(__file__).resolve().parents[1] / "assets"
DEFAULT_DEMOS = ASSETS / "demos" / "pi0_windows"
DEFAULT_POLICY = ASSETS / "policies" / "visual_pi0"


@dataclasses.dataclass(frozen=True)
class Scale:
    """The learner's size and schedule at one scale (flags of `irr-jax train`)."""
    backend: str
    envs: int
    batch: int
    utd: int  # gradient updates per env step of all envs
    hidden: str  # the actor's and critic's MLP widths
    warmup: int  # critic-only updates before the actor moves
    eval_every: int  # epochs between validation evaluations
    time_budget_s: float  # training wall clock (compile, validations and epochs; the final report comes after)
    final_seeds: str  # base-noise seeds of the one evaluation-layout report
    init_alpha: float  # SAC's initial temperature (log alpha moves ~3e-4 per update: start near where it ends)


SCALES = {
    # docs/benchmarks.md ("A recipe that gains in 200 k env steps"): UTD 8 on small nets (128 x 128, batch 256)
    # costs the 2-core CPU what UTD 2 on 256 x 256 / 512 did, and the oracle run gained from 64 k env steps (0.70 on
    # validation at 192 k) where the old recipe waited ~450 k; budget sized for <= 15 min with the install
    "cpu": Scale("mujoco", envs=64, batch=256, utd=8, hidden="128,128", warmup=2000, eval_every=10,
                 time_budget_s=600, final_seeds="0,1", init_alpha=0.01),
    "full": Scale("mjx", envs=1024, batch=4096, utd=8, hidden="256,256", warmup=2000, eval_every=4,
                  time_budget_s=1500, final_seeds="0,1,2,3", init_alpha=0.01),
}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/main", help="run directory")
    ap.add_argument("--scale", default="cpu", choices=sorted(SCALES),
                    help="cpu: 64 MuJoCo envs, 600 s of training (<= 15 min in all on 2 cores); full: 1024 MJX envs, "
                    "1500 s (a GPU)")
    ap.add_argument("--time-budget", type=float, help="training wall clock in s (default: the scale's)")
    ap.add_argument("--demos", default=str(DEFAULT_DEMOS),
                    help="demonstrations for the bank: a dataset directory or a window export (irr-jax windows)")
    ap.add_argument("--policy", default=str(DEFAULT_POLICY), help="the visual policy whose frozen encoder is phi")
    ap.add_argument("--reward", default="irr", choices=["irr", "irr-decision"],
                    help="r_T: eq. 5's graded score (default), or eq. 6's y-hat with the positive-only eta")
    ap.add_argument("--proprio-gate", default="none",
                    help="comma-separated p_t dimensions (e.g. gripper.width) gated to the successful demo windows' "
                    "range (q_T = 0 outside: a cube held closed-fingered above the container is no success); "
                    "default none: the gate removes IRR's false positives but learned less over 3 seeds "
                    "(docs/benchmarks.md)")
    ap.add_argument("--seed", type=int, default=0, help="learner seed")
    ap.add_argument("--resume", action="store_true", help="continue the training stage from OUT/train/ckpt")
    return ap


def _shown(path) -> str:
    """A path as the user would type it: relative to the working directory when under it."""
    p = pathlib.Path(path).resolve()
    try:
        return str(p.relative_to(pathlib.Path.cwd()))
    except ValueError:
        return str(path)


def _bank(args, out: pathlib.Path) -> dict:
    from irr_jax.data.window_export import load_demos
    from irr_jax.policies.visual import VisualPolicy
    from irr_jax.rewards.demo_bank import DemoBankConfig, build_demo_bank, save_demo_bank

    cfg = DemoBankConfig(pooling="grid4x4", eta_leave_out="episode",
                         proprio_gate=name_list(args.proprio_gate)).validate()
    bank, report = build_demo_bank(load_demos(args.demos), VisualPolicy.load(args.policy), cfg)
    report["policy"], report["data"] = _shown(args.policy), _shown(args.demos)
    save_demo_bank(bank, report, out)
    return report


def _quiet(fn, *a) -> int:
    """Run a stage's main with its stdout (its own JSON) discarded: the job prints one summary. Returns its status."""
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*a)


def _table(summary: dict) -> str:
    base, comb = summary["base_eval"], summary["combined_eval"]
    fmt = lambda e: (f"{e['successes']}/{e['episodes']} = {100 * e['success_rate']:.1f} % "  # noqa: E731
                     f"({100 * e['wilson95'][0]:.1f}-{100 * e['wilson95'][1]:.1f})")
    lines = ["", f"IRR main job: evaluation layouts (50 x {len(summary['eval_seeds'])} base seeds), Wilson 95 %",
             f"  base policy alone          {fmt(base)}",
             f"  base + IRR residual        {fmt(comb)}   (selected on validation at {summary['selected_step']:,} "
             "env steps)",
             f"  gain                       {100 * summary['gain']:+.1f} points"
             + ("  (intervals do not overlap)" if comb["wilson95"][0] > base["wilson95"][1] else "")]
    paired = summary.get("paired_vs_base")
    if paired:  # the same layouts and base-noise seeds: episode by episode
        lines.append(f"  paired (same {paired['episodes']} episodes) {paired['improved']} fixed, {paired['worsened']} "
                     f"broken: exact McNemar {p_text(paired['p_value'])}")
    lines += ["  wall clock                 " + ", ".join(f"{k} {v:.0f} s" for k, v in summary["wall_s"].items()),
              f"  report                     {summary['report']}", ""]
    return "\n".join(lines)


def run(args) -> dict:
    from irr_jax.cli import train
    from irr_jax.experiments import rq2_report

    out = pathlib.Path(args.out)
    scale = SCALES[args.scale]
    budget = scale.time_budget_s if args.time_budget is None else args.time_budget
    if budget <= 0:
        raise ValueError(f"--time-budget must be > 0 s, got {budget}")
    if not (pathlib.Path(args.policy) / "policy.json").exists():
        raise FileNotFoundError(f"--policy: {pathlib.Path(args.policy) / 'policy.json'} missing")
    if args.resume and not (out / "train" / "ckpt").exists():
        raise FileNotFoundError(f"--resume: no checkpoint in {out / 'train' / 'ckpt'}")
    walls, t0 = {}, time.perf_counter()
    bank_path = out / "bank" / "bank"
    if args.resume and pathlib.Path(str(bank_path) + ".json").exists():
        bank_report = json.loads(pathlib.Path(str(bank_path) + ".report.json").read_text())
    else:
        print(f"[1/3] bank: {_shown(args.demos)} embedded by phi ({_shown(args.policy)})", file=sys.stderr)
        bank_report = _bank(args, bank_path)
    walls["bank"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    print(f"[2/3] train: residual SAC, r_T = {args.reward}, {budget:.0f} s ({args.scale} scale)", file=sys.stderr)
    argv = ["--backend", scale.backend, "--envs", str(scale.envs), "--batch", str(scale.batch),
            "--utd", str(scale.utd), "--hidden", scale.hidden, "--warmup", str(scale.warmup),
            "--init-alpha", str(scale.init_alpha), "--eval-every", str(scale.eval_every),
            "--time-budget", str(budget),
            "--final-seeds", scale.final_seeds, "--reward", args.reward, "--bank", str(bank_path),
            "--phi", _shown(args.policy), "--seed", str(args.seed), "--no-replay-ckpt", "--progress",
            "--out", str(out / "train")] + (["--resume"] if args.resume else [])
    status = _quiet(train.main, argv)
    if status == 130:
        raise KeyboardInterrupt
    if status != 0:
        raise RuntimeError(f"the training stage ended with exit {status} (see above)")
    walls["train"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    print("[3/3] report", file=sys.stderr)
    status = _quiet(rq2_report.main, ["--run", f"irr={out / 'train'}", "--out", str(out / "report")])
    if status != 0:
        raise RuntimeError(f"the report stage ended with exit {status}")
    walls["report"] = time.perf_counter() - t2
    walls["total"] = time.perf_counter() - t0
    summ = json.loads((out / "train" / "summary.json").read_text())
    base, comb = summ["base_eval"], summ["selected_eval"]
    summary = {"what": "combined controller (imperfect scripted base + residual) trained with positive-only IRR; "
                       "residual features: the simulator's object poses (sim-only, privileged)",
               "scale": args.scale, "reward": args.reward, "bank": {"path": str(bank_path),
                                                                      "tau": bank_report["tasks"]["0"]["tau"],
                                                                      "eta": bank_report["tasks"]["0"]["eta"],
                                                                      "labels_used": 0},
               "env_steps": summ["env_steps"], "selected_step": comb.get("step", summ["best_step"]),
               "base_eval": base, "combined_eval": comb, "final_eval": summ["final_eval"],
               "gain": comb["success_rate"] - base["success_rate"], "eval_seeds": summ["eval_seeds"],
               "paired_vs_base": summ.get("paired_vs_base", {}).get("selected_eval"),
               "residual_beats_base_on_validation": summ["residual_beats_base"],
               "report": str(out / "report" / "report.md"), "wall_s": walls}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(_table(summary), file=sys.stderr)
    return summary


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        summary = run(args)
    except KeyboardInterrupt:
        print(f"stopped; `irr-jax run --out {args.out} --resume` continues from the last checkpoint", file=sys.stderr)
        return 130
    except BAD_INPUT as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if wants_json():  # on a terminal the table above is the output
        print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
