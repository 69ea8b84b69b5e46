"""Train the residual SAC on the Racer 3 cell over a base policy; evaluate the combined controller.

    irr-jax train --backend mjx --envs 1024 --utd 8 --batch 4096 --out runs/residual                      # GPU
    irr-jax train --envs 64 --batch 512 --eval-every 10 --no-replay-ckpt --time-budget 1500 --out runs/cpu
                                                                                          # CPU: ~27 min, > 90 %
    irr-jax train --envs 16 --epochs 2 --iterations 20 --out runs/smoke                                  # smoke
    irr-jax train ... --resume                                                                           # continue
    irr-jax train --base visual --base-checkpoint assets/policies/visual_pi0_dagger --reward irr --bank B \
        --phi assets/policies/visual_pi0_dagger ...                      # the faithful setting: phi is pi_0's own

Base: the imperfect scripted policy (privileged poses with injected errors, the paper's 56 % regime; the default)
or, with --base visual, an imitation-trained visual pi_0 (`irr-jax train-base`; it acts from the camera image(s),
so the env renders its view(s) at its encoder's resolution every step, and the IRR reward's window frames are those
same images).

Ctrl-C saves the state after the last logged epoch (exit 130); --resume continues from it. An OUT that holds
another run is refused (exit 2, nothing written) unless --overwrite (replace it whole) or --resume (continue it).


Reward: the oracle terminal reward (1 for verified success on the window; stands for the paper's human
outcome reward), the dense geometric window reward (--reward geometric), or IRR (--reward irr --bank B --phi P:
eq. 5 on the window frames embedded by the frozen encoder of the visual policy P, against the demo bank B; the
camera renders the window frames alone), or eq. 6's decision y-hat = [eq. 5 >= eta] as r_T with the bank's eta:
--reward irr-decision for a positive-only eta (`irr-jax bank --eta-leave-out episode`: no failure labels), --reward
irr-calibrated for the eta that `irr-jax calibrate --calibrate` chose on labelled attempts (the same function;
config.json records the bank report's eta rule and the labels it used). Features: privileged poses
(sim-only, flagged; the default) or with --features image phi's embedding z_t of each step's image (what the
robot can compute: such a residual exports), then proprio, task, the attempt clock (unless --no-time-feature)
and a0.
Evaluation hygiene: the periodic evaluations and the best-so-far selection use the 50 *validation* layouts; the
zero residual (the base policy alone, the initial state) is the first candidate, so ckpt/best/ is never below the
base on validation. The 50 *evaluation* layouts are used once, at the end: the final policy and the selected
(best/) one, each pooled over --final-seeds draws of the base's noise, beside the base alone on the same seeds.
Writes config.json (the resolved flags and learner config), progress.jsonl (env steps, wall clock, training
metrics, validation success with its Wilson interval), curve.png (validation success vs env steps and vs wall
clock), tb/ (the same metrics as TensorBoard event files), summary.json (`final_eval`, `selected_eval`,
`base_eval`; `residual_beats_base` says whether selection ever found a residual better than the base), and orbax
checkpoints in ckpt/ after every evaluation (periodic + best-so-far; the replay buffer too unless
--no-replay-ckpt).
It runs `ResidualSAC.epoch` itself (as `irr_jax.agents.sac.train` does) so it can evaluate between epochs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import jax

from irr_jax.agents.checkpoint import CheckpointError, Checkpoints
from irr_jax.agents.residual import ResidualConfig
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.agents.trained import path_record
from irr_jax.cli.run_folder import changed_flags, check_at_least, clear_run_outputs, guard_run_folder
from irr_jax.cli.run_record import flag_name
from irr_jax.cli_support import BAD_INPUT, emit_summary, int_list, wants_json
from irr_jax.envs import make
from irr_jax.evaluation import evaluate, evaluate_seeds
from irr_jax.experiments import RunSchedule, TrainingInterrupted, final_report, train_with_selection
from irr_jax.experiments.reward_preparation import FILE as PREPARATION_FILE
from irr_jax.experiments.reward_preparation import read_bank_report, reward_preparation
from irr_jax.experiments.tensorboard_log import TensorBoardLog
from irr_jax.policies.base_choice import BASE_KINDS, load_base, merge_env_overrides, shared_encoder_pass
from irr_jax.rewards.demo_bank import bank_camera  # noqa: F401  (the reward's view: re-exported)
from irr_jax.rewards.terminal import geometric_reward


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"], help="physics: MuJoCo C or MJX")
    ap.add_argument("--base", default="imperfect", choices=BASE_KINDS,
                    help="base policy pi_0: the imperfect scripted one (privileged poses) or a visual pi_0")
    ap.add_argument("--base-checkpoint", help="--base visual: its policy directory (default: "
                    "assets/policies/visual_pi0_dagger, the shipped pi_0)")
    ap.add_argument("--envs", type=int, default=64, help="parallel envs")
    ap.add_argument("--epochs", type=int, default=1000, help="upper bound; --time-budget usually stops the run")
    ap.add_argument("--iterations", type=int, default=100, help="iterations per compiled epoch")
    ap.add_argument("--utd", type=int, default=2, help="gradient updates per iteration")
    ap.add_argument("--batch", type=int, default=512, help="transitions per gradient update")
    ap.add_argument("--eval-every", type=int, default=10,
                    help="epochs between evaluations on the 50 validation layouts")
    ap.add_argument("--buffer", type=int, default=1_000_000,
                    help="replay capacity in transitions (rounded down to a multiple of --envs): ~2.3 kB each with "
                    "z_t features, so a run shorter than 1 M env steps can hold all of them in less memory")
    ap.add_argument("--n-step", type=int, default=5, help="steps of the n-step return")
    ap.add_argument("--gamma", type=float, default=0.99, help="discount per control step")
    ap.add_argument("--tau", type=float, default=SACConfig.tau,
                    help="target critic's Polyak rate per update (its lag is about 1 / tau updates)")
    ap.add_argument("--hidden", default=",".join(map(str, SACConfig.hidden)),
                    help="hidden widths of the actor and critic MLPs, comma-separated")
    ap.add_argument("--lr", type=float, default=SACConfig.learning_rate, help="Adam's learning rate (all nets)")
    ap.add_argument("--devices", type=int, default=1, help="data-parallel devices (0 = all)")
    ap.add_argument("--reward", default="oracle",
                    choices=["oracle", "geometric", "irr", "irr-decision", "irr-calibrated", "vip"],
                    help="r_T: verified success, the geometric stand-in, eq. 5 (irr), eq. 6's decision, or VIP's "
                    "goal distance (an external encoder, --vip)")
    ap.add_argument("--vip", help="--reward vip: a VIP encoder directory (irr-jax train-vip)")
    ap.add_argument("--bank", help="--reward irr: a reference bank (irr_jax.rewards.demo_bank) with tau")
    ap.add_argument("--phi", help="--reward irr: the visual policy directory whose frozen encoder made the bank")
    ap.add_argument("--k", type=int, default=5, help="--reward irr: neighbours of eq. 3")
    ap.add_argument("--features", default="privileged", choices=["privileged", "image"],
                    help="the residual's inputs besides proprio, task, clock and a0: the simulator's object poses "
                    "(sim-only, never exported) or z_t, phi's embedding of each step's image (exportable; needs "
                    "--phi; the camera renders every step)")
    ap.add_argument("--feature-pooling", default="mean", help="--features image: eq. 1's pooling of z_t")
    ap.add_argument("--seed", type=int, default=0, help="learner seed (envs, exploration, networks)")
    ap.add_argument("--init-log-std", type=float, default=-2.0,
                    help="pre-tanh exploration std at the start (exp(-1) noise halves the base's training success)")
    ap.add_argument("--residual-l2", type=float, default=0.1, help="actor penalty lambda |delta|^2")
    ap.add_argument("--warmup", type=int, default=500, help="critic-only updates before the actor moves")
    ap.add_argument("--init-alpha", type=float, default=SACConfig.init_alpha,
                    help="SAC's initial entropy temperature (tuned down by Adam at the learning rate: log alpha moves "
                    "about 3e-4 per update, so a high start costs thousands of updates)")
    ap.add_argument("--no-time-feature", action="store_true", help="leave the attempt clock out of the features")
    ap.add_argument("--bound-translation", type=float, default=ResidualConfig.translation, help="B, m per step")
    ap.add_argument("--bound-rotation", type=float, default=ResidualConfig.rotation, help="B, rad per step")
    ap.add_argument("--time-budget", type=float, default=0.0,
                    help="seconds: stop after the epoch that crosses it (then evaluate and write the summary)")
    ap.add_argument("--final-seeds", default="0,1,2,3",
                    help="base-policy seeds of the final evaluation (pooled over the 50 layouts each; '' = skip)")
    ap.add_argument("--resume", action="store_true", help="continue the run in OUT from its newest checkpoint (its "
                    "flags must be the run's own, but for --epochs, --time-budget, --final-seeds and --progress)")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace the run already in OUT (its config, log, summary, TensorBoard files, checkpoints)")
    ap.add_argument("--no-replay-ckpt", action="store_true", help="checkpoints without the replay buffer")
    ap.add_argument("--progress", action="store_true",
                    help="a progress bar on stderr (over --time-budget, or the epochs) instead of a JSON line per "
                    "epoch on stdout")
    ap.add_argument("--out", default="runs/residual", help="run directory")
    args = parse_args(ap, argv, "train")
    try:
        return _train(args)
    except TrainingInterrupted as e:  # Ctrl-C: the last logged epoch is checkpointed
        print(e, file=sys.stderr)
        return 130
    except (*BAD_INPUT, CheckpointError) as e:  # a missing bank or policy, a refused config, --resume of a run
        print(f"error: {e}", file=sys.stderr)  # no checkpoint of which restores: one line, exit 2
        return 2


# What a run writes in OUT (--overwrite removes these, and only these, first) and the flags a --resume may change.
RUN_OUTPUTS = ("config.json", PREPARATION_FILE, "progress.jsonl", "summary.json", "curve.png", "tb", "ckpt",
               "command.json")
RESUME_FREE = {"resume", "overwrite", "progress", "config", "epochs", "time_budget", "final_seeds"}


def _check_flags(args, out: pathlib.Path) -> RunSchedule:
    """Every refusal that needs no input loaded, before anything is loaded, compiled or written: numbers out of
    range, a folder that holds another run (without --overwrite or --resume), a --resume that is not this run."""
    check_at_least(args, {"envs": 1, "epochs": 1, "iterations": 1, "utd": 1, "batch": 1, "eval_every": 1,
                          "buffer": 1, "n_step": 1, "k": 1, "devices": 0, "time_budget": 0})
    schedule = RunSchedule(args.epochs, args.eval_every, args.time_budget)
    previous = guard_run_folder(out, args.overwrite, args.resume)
    if previous is not None:
        changed = changed_flags(previous.get("flags", {}), vars(args), RESUME_FREE)
        if changed:
            dest, (was, now) = next(iter(changed.items()))
            raise ValueError(f"--resume: {flag_name(dest)} was {was!r} in the run in {out}, got {now!r}; a resumed "
                             f"run keeps its flags (only {', '.join(sorted(map(flag_name, RESUME_FREE)))} may change)")
        ckpt = out / "ckpt"
        if not (ckpt.is_dir() and any(p.name.isdigit() for p in ckpt.iterdir())):
            raise ValueError(f"--resume: the run in {out} has no checkpoint yet ({ckpt}); start it again with "
                             f"--overwrite")
    return schedule


def _train(args) -> int:
    out = pathlib.Path(args.out)
    schedule = _check_flags(args, out)
    hidden = int_list(args.hidden, "--hidden", minimum=1, nonempty=True)
    seeds = list(int_list(args.final_seeds, "--final-seeds", minimum=0))
    reward, encoder, embed = None, None, None  # None: the env's own oracle reward; no image features
    base = load_base(args.base, args.base_checkpoint)
    env_kw = {}
    if args.features == "image" and not args.phi:
        raise ValueError("--features image needs --phi (its frozen encoder makes z_t)")
    phi = None
    if args.phi:
        from irr_jax.policies.visual import VisualPolicy

        phi = VisualPolicy.load(args.phi)
    rep = None  # the bank's report, read once: its camera here, its eta and labels in the run's preparation record
    if args.reward in ("irr", "irr-decision", "irr-calibrated"):
        if not (args.bank and args.phi):
            raise ValueError(f"--reward {args.reward} needs --bank and --phi")
        from irr_jax.rewards import ReferenceBank
        from irr_jax.rewards.terminal import irr_bank_reward

        bank = ReferenceBank.load(args.bank)
        rep = read_bank_report(args.bank)
        camera = bank_camera(rep, args.bank)
        # a wrist bank beside an env that renders every step (image features, or a visual base): the env serves the
        # wrist view as obs["wrist_image"] beside the third-person image, and the reward reads it there
        wrist_beside = camera == "wrist" and (args.features == "image" or base.env_overrides.get("render", False))
        # eq. 1's pooling: the bank's own; irr-calibrated: r_T = y-hat with the bank's (calibrated) eta
        reward = irr_bank_reward(phi, bank, k=args.k, decision=args.reward != "irr",
                                 image_key="wrist_image" if wrist_beside else "image")
        encoder = dataclasses.asdict(phi.embedding_spec(bank.spec.pooling))
        # renders the window frames alone, from the camera the bank's endpoints were seen by (or, wrist_beside,
        # every step's both views)
        env_kw = ({"render": True, "render_size": phi.config.image_size, "wrist_image": True} if wrist_beside else
                  {"camera": True, "render_size": phi.config.image_size, "render_camera": camera})
    elif args.reward == "geometric":
        reward = geometric_reward()
    elif args.reward == "vip":
        if not args.vip:
            raise ValueError("--reward vip needs --vip (a VIP encoder directory: irr-jax train-vip)")
        from irr_jax.external.vip import VIPEncoder, vip_terminal_reward

        vip = VIPEncoder.load(args.vip)
        reward = vip_terminal_reward(vip)
        encoder = {"vip": args.vip, "image_size": vip.config.image_size, "d_start": vip.d_start}
        # the camera at the demos' frame size (what VIP trained on, resized by the encoder itself)
        env_kw = {"camera": True, "render_size": int(vip.report.get("source_frame_size", vip.config.image_size))}
    if args.features == "image":  # z_t = phi's embedding of every step's image: the robot can compute it
        pooling = args.feature_pooling
        spec = phi.embedding_spec(pooling)  # refuses an unknown pooling
        embed = lambda img: phi.embed(img[None], pooling)[0]  # noqa: E731
        encoder = dataclasses.asdict(spec)  # the spec the exported residual checks z_t against
        env_kw = {"render": True, "render_size": phi.config.image_size,
                  **({"wrist_image": True} if env_kw.get("wrist_image") else {})}
    env_kw = merge_env_overrides(base.env_overrides, env_kw, f"--reward {args.reward} / --features {args.features}")
    env = make("cube_to_container", backend=args.backend, **env_kw)
    cfg = SACConfig(num_envs=args.envs, epochs=1, iterations_per_epoch=args.iterations,
                    updates_per_iteration=args.utd, batch_size=args.batch,
                    buffer_capacity=max(args.batch, 4 * args.envs, args.buffer // max(1, args.envs) * args.envs),
                    residual=ResidualConfig(args.bound_translation, args.bound_rotation),
                    n_step=args.n_step, gamma=args.gamma, tau=args.tau, hidden=hidden,
                    learning_rate=args.lr, devices=args.devices,
                    seed=args.seed, init_log_std=args.init_log_std, actor_warmup_updates=args.warmup,
                    init_alpha=args.init_alpha,
                    residual_l2=args.residual_l2, time_feature=not args.no_time_feature,
                    sim_only_features=args.features == "privileged")
    shared = shared_encoder_pass(base, phi, args.feature_pooling) if embed is not None else None
    sac = ResidualSAC(env, base.policy, cfg, reward=reward, embed=embed,
                      base_with_embedding=shared)  # refuses a bad config
    if args.overwrite:  # the old run goes whole: its checkpoints never sit beside the new config
        clear_run_outputs(out, RUN_OUTPUTS)
    out.mkdir(parents=True, exist_ok=True)  # after the inputs loaded: a refused run leaves no directory
    (out / "config.json").write_text(json.dumps({"flags": vars(args), "learner": dataclasses.asdict(cfg)},
                                                 indent=2, default=str) + "\n")
    # the labels and compute the reward needed, kept with the run (the bank or encoder it names may not travel)
    (out / PREPARATION_FILE).write_text(json.dumps(reward_preparation(vars(args), rep), indent=2) + "\n")
    start = time.perf_counter()
    init, epoch = sac.compiled()
    ts = init(jax.random.PRNGKey(cfg.seed))
    ckpt = Checkpoints(out / "ckpt", save_replay=not args.no_replay_ckpt)
    # base and phi by content hash and by a path relative to the checkpoint (found from any working folder)
    base_record = ({**base.record, "from_checkpoint": path_record(base.record["checkpoint"], ckpt.dir)[
        "from_checkpoint"]} if base.record.get("checkpoint") else base.record)
    phi_ref = ({**path_record(args.phi, ckpt.dir), "weights_sha256": phi.meta.get("weights_sha256")}
               if phi is not None else None)
    meta = {"env_config": env.config, "env": "cube_to_container", "base_policy": base_record,
            "reward": args.reward, "encoder": encoder, "bank": args.bank, "phi": args.phi, "phi_ref": phi_ref,
            "selection_layouts": "validation"}
    # the base alone runs as the combined controller with the initial residual, exactly zero (its output layer starts
    # at zero weight and bias: a0 + B * tanh(0) = a0), so base and residual evaluations share one compiled rollout
    zero = sac.policy_params(ts)
    combined = lambda params: {"residual": sac.residual_apply, "residual_params": zero if params is None else params}
    named = lambda params, ev: {**ev, "controller": "base policy" if params is None else ev["controller"]}
    validate = lambda params: named(params, evaluate(base.policy, env=env, split="validation",
                                                     **combined(params)))
    report = (lambda params: evaluate_seeds(base.policy, seeds, env=env, **combined(params))["pooled"]) \
        if seeds else None
    tb = TensorBoardLog(out / "tb")  # tensorboard --logdir runs/ shows the run as it goes
    show = _progress(args) if args.progress else _row_printer()
    rows, ts = train_with_selection(sac, epoch, ts, validate, ckpt, schedule, out / "progress.jsonl", cfg, meta,
                                    resume=args.resume,
                                    echo=lambda row: (show(row), tb(row)))
    tb.close()
    show(None)
    final = rows[-1]
    summary = {"controller": f"combined controller ({base.description} + residual)", "base_policy": base.record,
               "sim_only_features": cfg.sim_only_features, "features": args.features,
               "z_t_encoder_pass": None if embed is None else ("shared with the base" if shared else "its own"),
               "reward": args.reward, "n_step": args.n_step, "utd": args.utd, "time_feature": cfg.time_feature,
               "B": {"translation_m": cfg.residual.translation, "rotation_rad": cfg.residual.rotation},
               "envs": args.envs, "batch": args.batch, "device": str(jax.devices()[0].device_kind),
               "base_validation_success": rows[0]["success"], "final_validation_success": final.get("success"),
               "final_validation_wilson95": final.get("wilson95"), "env_steps": int(ts.env_steps),
               "updates": int(ts.updates), "env_steps_per_s": int(ts.env_steps) / max(1e-9, final["wall_s"]),
               "train_wall_s": final["wall_s"], "eval_seeds": seeds}
    summary.update(final_report(sac, ts, ckpt, report))
    summary["wall_s"] = time.perf_counter() - start
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _plot(rows, out / "curve.png")
    emit_summary(summary)
    return 0


def _row_printer():
    """echo(row) for a JSON line per epoch: on stdout at a terminal; on stderr when stdout is piped, so that stdout
    is one JSON document (the summary). echo(None), the end, prints nothing."""
    stream = sys.stderr if wants_json() else sys.stdout

    def show(row):
        if row is not None:
            print(json.dumps(row), file=stream, flush=True)

    return show


def _progress(args):
    """echo(row) for a tqdm bar over the time budget (s) or the epochs, with env steps and validation success."""
    from tqdm import tqdm

    timed = args.time_budget > 0
    fmt = "{l_bar}{bar}| {n_fmt}/{total_fmt} s [{elapsed}<{remaining}{postfix}]" if timed else None
    bar = tqdm(total=int(args.time_budget) if timed else args.epochs, unit="epoch", bar_format=fmt,
               file=sys.stderr, desc="train")
    last = {"success": None}

    def show(row):
        if row is None:
            bar.close()
            return
        if "success" in row:
            last["success"] = row["success"]
        bar.update((min(int(row["wall_s"]), bar.total) - bar.n) if timed else int(row["env_steps"] > 0))  # row 0:
        # the base alone, before any epoch; every later row is one epoch, evaluated or not
        bar.set_postfix(env_steps=row["env_steps"], validation=last["success"], refresh=False)

    return show


def _plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [r for r in rows if "success" in r]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for a, key, label in ((ax[0], "env_steps", "env steps"), (ax[1], "wall_s", "wall clock (s)")):
        a.plot([r[key] for r in pts], [r["success"] for r in pts], marker="o")
        a.fill_between([r[key] for r in pts], [r["wilson95"][0] for r in pts], [r["wilson95"][1] for r in pts],
                       alpha=0.2)
        a.axhline(rows[0]["success"], color="gray", ls="--", lw=1, label="base policy alone")
        a.axhline(0.9, color="green", ls=":", lw=1, label="90 % target")
        a.set(xlabel=label, ylabel="success (50 validation layouts, combined controller)", ylim=(0, 1))
        a.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
