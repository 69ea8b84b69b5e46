"""The main job: IRR end to end on the embedded default, from the demos' endpoints to a measured gain and a report.

    irr-jax run                                    # the paper's loop over the visual pi_0: ~14 min on a 2-core CPU
    irr-jax run --base imperfect                   # the fast privileged setting: the scripted base, ~14 min
    irr-jax run --scale full --out runs/main_full  # 1024 envs: for a GPU (not yet run on one)
    irr-jax run --resume                           # continue a stopped run (Ctrl-C checkpoints first)
    irr-jax run --seed 1 --overwrite               # replace the job in OUT (refused without: nothing is mixed)
    irr-jax run --config pipeline.toml             # [run] sets the job's flags, [bank]/[train]/[report] its stages'

Stages, each into the run directory (default runs/main):
1. bank/: eq. 2's reference bank of the shipped demonstrations' successful endpoints (245 simulated
   teleoperation demos, 5 sessions; session 4 held out), embedded by phi, the frozen encoder of the base's visual
   policy; tau from other sessions' endpoints, eta positive-only (no failure label anywhere: `irr-jax bank`); the
   gripper gate on the successful demo windows' gripper range (--proprio-gate). For the visual base: the wrist
   camera's endpoint frames (assets/demos/pi0_windows_wrist), max pooling, eta by leaving one bank session out and
   the stillness gate (RQ1's measured detector); for the imperfect base: the third-person frames
   (assets/demos/pi0_windows), 4x4 grid pooling, eta from the bank's own successes.
2. train/: the residual SAC (`irr-jax train`), selected on the 50 validation layouts; the base alone and the
   selected combined controller reported once on the 50 evaluation layouts. Two bases (--base):
   - visual (default): the imitation-trained pi_0 (assets/policies/visual_pi0_dagger, DAgger; phi is its own
     encoder, which sees the wrist view too), r_T = eq. 6's y-hat on the wrist view's window, the residual on the
     inputs that export to the robot (z_t from pi_0's encoder pass, p_t, task, clock, a0), B = 2 mm per step,
     128 k env steps (20 epochs). At 960 k env steps on one H200 (3 learner seeds) this reward gained 1.07 of the
     oracle's gain, accepting no failure in training (docs/results/rq2_wrist_detector_gpu).
   - imperfect: the scripted base with privileged object-pose features (sim-only), phi of assets/policies/visual_pi0,
     r_T = eq. 5's graded score, no gate, 600 s of training (0.94 of the oracle's gain on validation over 3 seeds).
3. report/: learning curves (verified success on validation and the training episodes' mean IRR reward against
   env steps and wall clock), eq. 6's agreement with verified success (`irr-jax report`).
With --config FILE, each stage also reads its own table of the file ([train] envs = 128 wins over the scale's 64),
all of them checked before the first stage starts; the flags that join the stages (out, data, policy, bank, phi,
run, resume, reward) are the job's own. Each stage leaves its run record (resolved flags, summary) in its output.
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

from irr_jax.cli_support import BAD_INPUT, wants_json
from irr_jax.stats import p_text

ASSETS = pathlib.Path(__file__).resolve().parents[2] / "assets"
if not ASSETS.exists():  # installed as a wheel: assets shipped inside the package
    ASSETS = pathlib.Path(__file__).resolve().parents[1] / "assets"
DEFAULT_DEMOS = ASSETS / "demos" / "pi0_windows"
WRIST_DEMOS = ASSETS / "demos" / "pi0_windows_wrist"  # the same 245 demos' windows seen by the wrist camera
# RQ1's measured detector (docs/benchmarks.md, "A detector that sees the cube"): the wrist view's endpoint, max
# pooling, eta by leaving one demo session out, the gripper and stillness gates
WRIST_BANK = ("--pooling", "max", "--eta-leave-out", "session", "--stillness")


@dataclasses.dataclass(frozen=True)
class BaseRecipe:
    """What the job trains over one base policy: phi's checkpoint (the visual base's own), r_T, the gate and the
    residual's inputs (flags of `irr-jax train`)."""
    policy: pathlib.Path  # phi's visual policy; for the visual base also the base itself
    reward: str
    proprio_gate: str
    epochs: int  # > 0: training ends after this many epochs (env steps = epochs x 100 x envs); 0: the time budget
    train_flags: tuple[str, ...]  # the base's own `irr-jax train` flags ({policy}: the policy's path)
    what: str  # what the summary's numbers are
    final_seeds: str = ""  # the evaluation-layout report's base-noise seeds ("": the scale's)
    backend: str = ""  # the physics at every scale ("": the scale's)
    demos: pathlib.Path = DEFAULT_DEMOS  # the bank's demonstrations (a window export of the camera it sees by)
    bank_flags: tuple[str, ...] = ("--pooling", "grid4x4", "--eta-leave-out", "episode")  # `irr-jax bank`'s


BASES = {
    # docs/benchmarks.md ("RQ2 over the visual pi_0 with exportable inputs"): 3 learner seeds on the CPU, 4 on an H100
    "visual": BaseRecipe(
        ASSETS / "policies" / "visual_pi0_dagger", reward="irr-decision", proprio_gate="gripper.width", epochs=20,
        train_flags=("--base", "visual", "--base-checkpoint", "{policy}", "--features", "image",
                     "--feature-pooling", "grid2x2", "--bound-translation", "0.002", "--bound-rotation", "0",
                     "--init-log-std", "-3", "--buffer", "131072"),
        final_seeds="0",  # pi_0 acts from the image alone: one pass of the 50 layouts, as in the measured runs
        # pi_0 learned from MuJoCo C demos; on MJX it scored 0.32-0.38 on validation against 0.56-0.58 (one H100,
        # docs/benchmarks.md), and MuJoCo C on a GPU host's cores ran this recipe 5-20x faster than MJX there
        backend="mujoco", demos=WRIST_DEMOS, bank_flags=WRIST_BANK,
        what="combined controller (the imitation-trained visual pi_0 + residual) trained with positive-only IRR "
             "(eq. 6's y-hat on the wrist view's endpoint, gripper and stillness gates); residual inputs "
             "exportable: z_t from pi_0's own encoder pass, p_t, task, clock, a0"),
    # docs/benchmarks.md ("eq. 5's graded score as the reward"): 3 learner seeds at 320 k env steps
    "imperfect": BaseRecipe(
        ASSETS / "policies" / "visual_pi0", reward="irr", proprio_gate="none", epochs=0, train_flags=(),
        what="combined controller (imperfect scripted base + residual) trained with positive-only IRR; residual "
             "features: the simulator's object poses (sim-only, privileged)"),
}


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
                    help="cpu: 64 MuJoCo envs (<= 15 min in all on 2 cores); full: 1024 envs for a GPU (MJX for the "
                    "scripted base; the visual pi_0 keeps MuJoCo C, the physics it learned on)")
    ap.add_argument("--base", default="visual", choices=sorted(BASES),
                    help="visual (default): the imitation-trained pi_0, exportable residual inputs, 128 k env steps; "
                    "imperfect: the scripted base, privileged features, the scale's time budget")
    ap.add_argument("--time-budget", type=float,
                    help="training wall clock in s (default: the scale's for --base imperfect; none for visual, "
                    "which trains 20 epochs)")
    ap.add_argument("--demos", help="demonstrations for the bank: a dataset directory or a window export (irr-jax "
                    "windows) of the camera the base's bank sees by (default: the base's, "
                    "assets/demos/pi0_windows_wrist for visual, assets/demos/pi0_windows for imperfect)")
    ap.add_argument("--policy", help="the visual policy whose frozen encoder is phi (and, for --base visual, the "
                    "base itself; default: the base's, assets/policies/visual_pi0_dagger or visual_pi0)")
    ap.add_argument("--reward", choices=["irr", "irr-decision"],
                    help="r_T: eq. 5's graded score, or eq. 6's y-hat with the positive-only eta (default: the base's, "
                    "irr-decision for visual, irr for imperfect)")
    ap.add_argument("--proprio-gate",
                    help="comma-separated p_t dimensions (e.g. gripper.width) gated to the successful demo windows' "
                    "range (q_T = 0 outside: a cube held closed-fingered above the container is no success), or "
                    "none; default: the base's (gripper.width for visual: it lifted pi_0 most; none for imperfect, "
                    "where it learned less over 3 seeds: docs/benchmarks.md)")
    ap.add_argument("--seed", type=int, default=0, help="learner seed")
    ap.add_argument("--resume", action="store_true", help="continue the training stage from OUT/train/ckpt")
    ap.add_argument("--overwrite", action="store_true", help="replace the job already in OUT (its bank, training "
                    "run, report and summary)")
    return ap


JOB_OUTPUTS = ("bank", "train", "report", "summary.json", "command.json")  # what --overwrite removes first


def _shown(path) -> str:
    """A path as the user would type it: relative to the working directory when under it."""
    p = pathlib.Path(path).resolve()
    try:
        return str(p.relative_to(pathlib.Path.cwd()))
    except ValueError:
        return str(path)


WIRED = {"out", "data", "policy", "bank", "phi", "run", "resume", "reward"}  # what joins the stages: the job's own


class StageFailed(RuntimeError):
    """A stage ended with a non-zero exit status (it said why on stderr)."""

    def __init__(self, name: str, status: int):
        super().__init__(f"the {name} stage ended with exit {status} (see above)")
        self.status = status


def _stage_argv(name: str, argv: list[str], config: str | None) -> list[str]:
    """The stage's flags: with the job's --config file, its [NAME] table wins over the job's choices for that stage
    (e.g. [train] envs = 128), except the flags that wire the stages together (WIRED: the job's own flags)."""
    from irr_jax.cli.run_record import flag_name, load_config

    if not config:
        return argv
    table, _ = load_config(config, name)
    wired = sorted(WIRED & set(table))
    if wired:
        raise ValueError(f"--config {config}: [{name}] {wired[0]} is set by `irr-jax run` itself (it joins the "
                         "stages); give the job's own flag instead")
    return _without(argv, {flag_name(k) for k in table}) + ["--config", config]


def _stage(name: str, argv: list[str]) -> None:
    """Run `irr-jax NAME ARGV` (ARGV from `_stage_argv`) with its stdout (its own summary) discarded: the job prints
    one; the stage leaves its run record in its own output. StageFailed on a non-zero exit (KeyboardInterrupt on
    130: Ctrl-C)."""
    from irr_jax.cli.main import main as dispatch

    status = _quiet(dispatch, [name, *argv])
    if status == 130:
        raise KeyboardInterrupt
    if status != 0:
        raise StageFailed(name, status)


def _check_stages(stages: dict[str, list[str]]) -> None:
    """Parse every stage's flags (ARGV from `_stage_argv`, with the --config file) before the first stage runs (a
    bad key in [train] is refused before the bank is built): StageFailed with the stage's exit status (its one-line
    error printed)."""
    import importlib

    from irr_jax.cli.commands import COMMANDS
    from irr_jax.cli.run_record import check_args

    for name, argv in stages.items():
        status = check_args(importlib.import_module(COMMANDS[name].module).main, argv)
        if status != 0:
            raise StageFailed(name, status)


def _without(argv: list[str], flags: set[str]) -> list[str]:
    """`argv` without the given flags and each one's value (a flag followed by a token not starting with --)."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in flags:
            i += 2 if i + 1 < len(argv) and not argv[i + 1].startswith("--") else 1
            continue
        out.append(argv[i])
        i += 1
    return out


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
             f"  the last policy            {fmt(summary['final_eval'])}   (at {summary['env_steps']:,} env steps: "
             "shown, not selected)",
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
    out = pathlib.Path(args.out)
    scale, recipe = SCALES[args.scale], BASES[args.base]
    policy = pathlib.Path(args.policy) if args.policy else recipe.policy
    reward = args.reward or recipe.reward
    demos = pathlib.Path(args.demos) if args.demos else recipe.demos
    gate = args.proprio_gate or recipe.proprio_gate
    budget = args.time_budget
    if budget is None and not recipe.epochs:
        budget = scale.time_budget_s
    if budget is not None and budget <= 0:
        raise ValueError(f"--time-budget must be > 0 s, got {budget}")
    if not (policy / "policy.json").exists():
        raise FileNotFoundError(f"--policy: {policy / 'policy.json'} missing")
    if args.resume and args.overwrite:
        raise ValueError("--resume continues the job in --out and --overwrite replaces it: give one of them")
    if args.resume and not (out / "train" / "ckpt").exists():
        raise FileNotFoundError(f"--resume: no checkpoint in {out / 'train' / 'ckpt'}")
    if not args.resume:  # another job's (or seed's) outputs are never mixed with this one's
        from irr_jax.cli.run_folder import guard_run_folder

        guard_run_folder(out, args.overwrite, False)
    bank_path = out / "bank" / "bank"
    stages = {
        "bank": ["--data", _shown(demos), "--policy", _shown(policy), *recipe.bank_flags,
                 "--proprio-gate", gate, "--out", str(bank_path)],
        "train": ["--backend", recipe.backend or scale.backend, "--envs", str(scale.envs), "--batch", str(scale.batch),
                  "--utd", str(scale.utd), "--hidden", scale.hidden, "--warmup", str(scale.warmup),
                  "--init-alpha", str(scale.init_alpha), "--eval-every", str(scale.eval_every),
                  *(["--time-budget", str(budget)] if budget is not None else []),
                  *(["--epochs", str(recipe.epochs)] if recipe.epochs else []),
                  *(a.format(policy=_shown(policy)) for a in recipe.train_flags),
                  "--final-seeds", recipe.final_seeds or scale.final_seeds, "--reward", reward,
                  "--bank", str(bank_path), "--phi", _shown(policy), "--seed", str(args.seed),
                  "--no-replay-ckpt", "--progress", "--out", str(out / "train"),
                  *(["--resume"] if args.resume else [])],
        "report": ["--run", f"irr={out / 'train'}", "--out", str(out / "report"),
                   *(["--overwrite"] if args.resume else [])],  # resumed: this job's own report is redone
    }
    stages = {name: _stage_argv(name, argv, args.config) for name, argv in stages.items()}
    if args.config:
        _check_stages(stages)
    if args.overwrite:  # every check passed: the old job goes whole
        from irr_jax.cli.run_folder import clear_run_outputs

        clear_run_outputs(out, JOB_OUTPUTS)
    walls, t0 = {}, time.perf_counter()
    if not (args.resume and pathlib.Path(str(bank_path) + ".json").exists()):
        print(f"[1/3] bank: {_shown(demos)} embedded by phi ({_shown(policy)})", file=sys.stderr)
        _stage("bank", stages["bank"])
    bank_report = json.loads(pathlib.Path(str(bank_path) + ".report.json").read_text())
    walls["bank"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    length = f"{budget:.0f} s" if budget is not None else f"{recipe.epochs} epochs"
    print(f"[2/3] train: residual SAC over the {args.base} base, r_T = {reward}, {length} ({args.scale} scale)",
          file=sys.stderr)
    _stage("train", stages["train"])
    walls["train"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    print("[3/3] report", file=sys.stderr)
    _stage("report", stages["report"])
    walls["report"] = time.perf_counter() - t2
    walls["total"] = time.perf_counter() - t0
    summ = json.loads((out / "train" / "summary.json").read_text())
    base, comb = summ["base_eval"], summ["selected_eval"]
    summary = {"what": recipe.what, "base": args.base,
               "scale": args.scale, "reward": reward, "bank": {"path": str(bank_path),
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
    from irr_jax.cli.run_record import parse_args, record_summary

    args = parse_args(_parser(), argv, "run")
    try:
        summary = run(args)
    except KeyboardInterrupt:
        print(f"stopped; `irr-jax run --out {args.out} --resume` continues from the last checkpoint", file=sys.stderr)
        return 130
    except BAD_INPUT as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except StageFailed as e:  # the stage printed its own error: one line, its status (2 on bad input)
        return e.status
    record_summary(summary)
    if wants_json():  # on a terminal the table above is the output
        print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
