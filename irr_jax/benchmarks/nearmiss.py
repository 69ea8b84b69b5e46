"""RQ1's near-miss benchmark: labelled terminal windows from scripted executions with controlled deviations.

    python -m irr_jax.benchmarks.nearmiss --out data/nearmiss --per-category 100          # LeRobot layout + JSON
    python -m irr_jax.benchmarks.nearmiss ... --policy assets/policies/visual_pi0 \
        --bank positive=runs/banks/pi0_g4 --bank calibrated=runs/banks/pi0_g4_cal                # + IRR's FPR
    windows = generate(NearMissConfig(per_category=8))                                  # in memory

The categories (`irr_jax.benchmarks.categories`: the expert made to miss in one controlled way each) run on freshly
sampled training layouts (never the validation or evaluation sets). Labels come from the simulator's verdict on every
window frame (`success`, `cause`), never from the intent; the category records the intent, and what happened is
recorded beside it (the cube's final offset from the container centre and its height). Windows are rendered
afterwards from the recorded window qpos (`render_windows`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.benchmarks.categories import (  # noqa: F401  (re-exported: the benchmark's public names)
    CATEGORIES,
    TASK2,
    TASK3,
    WALL_OUTER,
    WALL_TOP,
    NearMissConfig,
    category_env,
    category_params,
    category_policy,
)
from irr_jax.benchmarks.sanity import SANITY, derive_windows, paired_differences
from irr_jax.benchmarks.windows import render_windows, rollout_windows, sample_layouts
from irr_jax.envs import TerminationCause
from irr_jax.envs.config import CAMERAS, TABLE_HEIGHT
from irr_jax.envs.randomize_config import SHIFTS
from irr_jax.envs.termination import CUBE_HALF


def category_rollout(category: str, cfg: NearMissConfig) -> tuple:
    """(env, layouts, EpisodeResult) of one category's episodes; with `cfg.sitting` >= 0 the final states carry that
    sitting's scene, so every window is rendered in it (the physics and labels are the scene's own either way)."""
    env = category_env(category, cfg)
    key = jax.random.fold_in(jax.random.PRNGKey(cfg.seed), CATEGORIES.index(category))
    k_layout, k_roll = jax.random.split(key)
    layouts = sample_layouts(env.config, k_layout, cfg.size(category), cfg.layout_shift_m)
    res = rollout_windows(env, category_policy(category, cfg), layouts, k_roll)
    if cfg.sitting >= 0:
        from irr_jax.data.collect import session_scene

        scene = session_scene(env, cfg.sitting)
        cs = res.final_state.pipeline_state
        cs = cs.replace(scene=jax.tree.map(lambda v: jnp.broadcast_to(v, (len(layouts),) + v.shape), scene))
        res = dataclasses.replace(res, final_state=res.final_state.replace(pipeline_state=cs))
    return env, layouts, res


def generate_category(category: str, cfg: NearMissConfig, rollout: tuple | None = None) -> dict:
    """One category's windows: images uint8 [n, m, H, W, 3], p_t [n, m, 20] and per-window labels, causes,
    parameters, outcome. rollout: `category_rollout`'s result, when the caller has it."""
    env, layouts, res = rollout or category_rollout(category, cfg)
    images = render_windows(env, res, batch=cfg.batch)
    final = jax.vmap(env.policy_obs)(res.final_state)
    # the parameters the policy drew: they depend on the container pose alone, which no step moves (mocap)
    params = jax.vmap(lambda p: category_params(category, p, cfg, env.config.window_steps))(final["privileged"])
    priv = np.asarray(final["privileged"])
    rel = priv[:, 0:2] - priv[:, 10:12]
    extra = {"distractor_offset_m": np.abs(priv[:, 13:15] - priv[:, 10:12]).max(axis=1)} if (
        env.config.distractor) else {}  # where the wrong object ended (the other-container slot holds its pose)
    return {**extra, "images": images, "success": np.asarray(res.success), "cause": np.asarray(res.cause),
            "layouts": np.asarray(layouts),  # p_t of the m window frames: the final one (the arm is held still)
            "proprio": np.repeat(np.asarray(final["proprio"])[:, None], images.shape[1], 1),
            "task_id": np.argmax(np.asarray(final["task"]), axis=1),
            "offset_m": np.asarray(params["offset"]), "release_height_m": np.asarray(params["release_height"]),
            "hold_height_m": np.asarray(params["hold_height"]),
            "kick_frame": np.asarray(params["kick_frame"]),  # the transient's (-1: no kick)
            # window frames with the cube resting inside the target: 1 ... m - 1 on a failure is an enter-and-leave
            "inside_frames": np.asarray(res.final_state.pipeline_state.window_ok),
            "cube_offset_m": np.abs(rel).max(axis=1), "cube_height_m": priv[:, 2] - TABLE_HEIGHT - CUBE_HALF}


def generate(cfg: NearMissConfig | None = None) -> dict[str, dict]:
    """Every category of `cfg` (the defaults without one): {category: generate_category(...)}."""
    cfg = (cfg or NearMissConfig()).validate()
    out, correct_run = {}, None
    for c in cfg.categories:
        if c in SANITY:  # correct's own episodes, edited (validate() asks for correct among the categories)
            continue
        run = category_rollout(c, cfg)
        correct_run = run if c == "correct" else correct_run
        out[c] = generate_category(c, cfg, run)
    for c in (c for c in cfg.categories if c in SANITY):
        env, _, res = correct_run
        region = (env.config.layout.region_low, env.config.layout.region_high)
        out[c] = derive_windows(c, env, res, out["correct"], cfg.size(c), cfg.seed + CATEGORIES.index(c),
                                cfg.elsewhere_distance_m, region, lambda e, r: render_windows(e, r, batch=cfg.batch))
    return {c: out[c] for c in cfg.categories}


def summarize(windows: dict[str, dict]) -> dict:
    """Per category: windows, verified successes, causes, the realised cube offset (median, m), and the failures
    with the cube resting inside on some window frames but not all (`entered_and_left`: a transient match)."""
    out = {}
    for c, w in windows.items():
        causes = [TerminationCause(int(v)).name.lower() for v in w["cause"]]
        out[c] = {"windows": int(len(w["success"])), "successes": int(w["success"].sum()),
                  "causes": {k: causes.count(k) for k in sorted(set(causes))}}
        if "inside_frames" in w:  # datasets written before it was recorded lack it
            inside = np.asarray(w["inside_frames"])
            out[c]["entered_and_left"] = int(np.sum((inside > 0) & ~np.asarray(w["success"], bool)))
        for key in ("cube_offset_m", "cube_height_m", "distractor_offset_m"):  # generate()'s realised geometry
            if key in w:
                out[c][key.replace("_m", "_median_m")] = float(np.median(w[key]))
    return out


def score_irr(windows: dict[str, dict], phi, banks: dict, k: int = 5, scores_out: dict | None = None) -> dict:
    """IRR on every window (the learner's reward: eq. 5 against each bank with its tau; 0 for an abort) and eq.
    6's decisions with each bank's eta: per category the windows, verified successes, median r_T, and per bank
    the accepted windows, FPR (accepted failures / failures) and sensitivity; AUC of r_T over all windows.

    banks: {name: ReferenceBank} (e.g. positive-only and calibrated eta; one embedding pass serves all that
    share phi's pooling). scores_out, when given, receives {bank: {category: (r_T [n], eta [n])}} (the report's)."""
    from irr_jax.agents.rewards import irr_bank_reward
    from irr_jax.envs.config import NUM_TASK_IDS
    from irr_jax.rewards.metrics import acceptance, auc, auc_by_task, auc_interval

    rewards = {b: irr_bank_reward(phi, bank, k=k) for b, bank in banks.items()}
    windows_fn = {b: jax.jit(jax.vmap(rw.window)) for b, rw in rewards.items()}
    keys = {b: (bank.spec.pooling, bank.proprio_gate.names if bank.proprio_gate else ()) for b, bank in banks.items()}
    frames_fn = {key: jax.jit(jax.vmap(jax.vmap(next(rewards[b].frame for b in banks if keys[b] == key))))
                 for key in set(keys.values())}  # the records depend on phi, the pooling and the gated dims alone
    out, all_r, all_y = {"categories": {}}, {b: [] for b in banks}, []
    by_cat, acc_by_cat = {b: {} for b in banks}, {b: {} for b in banks}  # for the paired controls
    for c, w in windows.items():
        imgs = jnp.asarray(w["images"])
        n, m = imgs.shape[:2]
        task = jnp.asarray(np.eye(NUM_TASK_IDS, dtype=np.float32)[w["task_id"]])[:, None].repeat(m, 1)
        proprio = jnp.asarray(w["proprio"], jnp.float32)
        records = {key: fn({"image": imgs, "task": task, "proprio": proprio}) for key, fn in frames_fn.items()}
        row = {"windows": int(n), "successes": int(w["success"].sum())}
        y = w["success"].astype(bool)
        all_y.append(y)
        for b in rewards:
            r = np.asarray(windows_fn[b](records[keys[b]], jnp.ones((n, m), bool), jnp.asarray(w["cause"])))
            all_r[b].append(r)
            eta = None
            if banks[b].eta is not None:  # each window against its own task's eta (inf: a task the bank lacks)
                e, tid = np.asarray(banks[b].eta, np.float32), np.asarray(w["task_id"])
                eta = np.where(tid < len(e), e[np.minimum(tid, len(e) - 1)], np.inf)
            acc = r >= eta if eta is not None else np.zeros(n, bool)
            by_cat[b][c], acc_by_cat[b][c] = r, acc
            if scores_out is not None:
                scores_out.setdefault(b, {})[c] = (r, eta if eta is not None else np.full(n, np.inf))
            shown = None if eta is None else sorted({float(v) for v in eta if np.isfinite(v)}) or None
            row[b] = {"r_T_median": float(np.median(r)), "eta": shown[0] if shown and len(shown) == 1 else shown,
                      **acceptance(acc, y)}
        out["categories"][c] = row
    y, tid = np.concatenate(all_y), np.concatenate([w["task_id"] for w in windows.values()])
    for b in banks:
        r = np.concatenate(all_r[b])
        both = 0 < y.sum() < len(y)
        out[f"{b}_auc"] = float(auc(jnp.asarray(r), jnp.asarray(y))) if both else None
        out[f"{b}_auc_ci95"] = auc_interval(r, y) if both else None  # bootstrap over windows
        known = [t for t in range(banks[b].num_tasks) if banks[b].size(t)]  # a task without references scores 0
        out[f"{b}_auc_by_task"] = {t: v for t, v in auc_by_task(r, y, tid).items() if t in known}
        out[f"{b}_auc_by_task_ci95"] = {t: auc_interval(r[tid == t], y[tid == t]) for t in out[f"{b}_auc_by_task"]}
        if paired := paired_differences(windows, by_cat[b], acc_by_cat[b] if banks[b].eta is not None else None):
            out[f"{b}_paired"] = paired  # the controls: the same layouts with and without the cube in place
    return out


def read_dataset(path, categories=None) -> dict[str, dict]:
    """A benchmark written by `write_dataset` back as generate()'s windows (images, success, cause, task_id,
    proprio [n, m, 20], layouts), per category, in the order written: any detector can be scored on it."""
    from irr_jax.data.dataset import DemoDataset

    ds = DemoDataset(path)
    rows = ds.episodes
    if not rows or "category" not in rows[0]:
        raise ValueError(f"{path}: not a near-miss benchmark dataset (its episodes have no category)")
    names = [c for c in dict.fromkeys(r["category"] for r in rows) if categories is None or c in categories]
    if categories is not None and (missing := sorted(set(categories) - set(names))):
        have = sorted({r["category"] for r in rows})
        raise ValueError(f"{path}: no windows of categories {missing}; it has {have}")
    out = {}
    for c in names:
        sel = [r for r in rows if r["category"] == c]
        out[c] = {"images": np.stack([ds.window_frames(r["episode_index"]) for r in sel]),
                  "proprio": np.stack([ds.window_states(r["episode_index"]) for r in sel]),
                  "success": np.array([bool(r["success"]) for r in sel]),
                  "cause": np.array([int(TerminationCause[r["cause"].upper()]) for r in sel], np.int32),
                  "task_id": np.array([int(r["env_task_id"]) for r in sel]),
                  "layouts": np.array([r["layout"] for r in sel], np.float32)}
        if all("inside_frames" in r for r in sel):  # recorded since the transient kick (2026-12-22)
            out[c]["inside_frames"] = np.array([int(r["inside_frames"]) for r in sel], np.int32)
        if c in SANITY:  # the correct window each is made from
            out[c]["pair_index"] = np.array([int(r["pair_index"]) for r in sel], np.int32)
    return out


def write_dataset(windows: dict[str, dict], cfg: NearMissConfig, out, overwrite: bool = False) -> pathlib.Path:
    """The windows as a dataset in the project's demo format (LeRobot layout): one episode per window, its m
    frames all window frames, the category as the episode's session (and by name in its extra fields)."""
    from irr_jax.data.lerobot_format import DatasetWriter, EpisodeRecord, camera_key

    env = category_env("correct", cfg)
    writer = DatasetWriter(out, fps=round(1.0 / env.config.ctrl_dt), image_size=cfg.image_size,
                           robot_type="comau_racer3_hande", overwrite=overwrite, camera=camera_key(cfg.camera),
                           extra_info={"irr_jax": {"nearmiss_config": json.loads(json.dumps(
                               dataclasses.asdict(cfg))), "categories": list(CATEGORIES),
                               "window_steps": env.config.window_steps}})
    from irr_jax.data.collect import instruction

    task_text = {0: instruction("cube_to_container"), 1: instruction("cube_to_target_container", 0),
                 2: instruction("cube_to_target_container", 1), 3: instruction("cube_to_fixture")}
    for c, w in windows.items():
        for i in range(len(w["success"])):
            m = w["images"].shape[1]
            writer.add_episode(EpisodeRecord(
                frames=w["images"][i], state=w["proprio"][i].astype(np.float32),
                action=np.zeros((m, 7), np.float32), task=task_text[int(w["task_id"][i])],
                window_frame=np.ones(m, bool), phase=np.full(m, 2, np.int64), env_task_id=int(w["task_id"][i]),
                session=CATEGORIES.index(c), seed=cfg.seed, layout=w["layouts"][i],
                cause=TerminationCause(int(w["cause"][i])).name.lower(), success=bool(w["success"][i]),
                extra={"category": c, "offset_x_m": float(w["offset_m"][i, 0]),
                       "offset_y_m": float(w["offset_m"][i, 1]),
                       "release_height_m": float(w["release_height_m"][i]),
                       "hold_height_m": float(w["hold_height_m"][i]), "cube_offset_m": float(w["cube_offset_m"][i]),
                       "cube_height_m": float(w["cube_height_m"][i]),  # NaN: no distractor in the scene
                       "distractor_offset_m": float(w["distractor_offset_m"][i]) if "distractor_offset_m" in w
                       else float("nan"), "kick_frame": int(w["kick_frame"][i]),
                       "inside_frames": int(w["inside_frames"][i]),
                       "pair_index": int(w["pair_index"][i]) if "pair_index" in w else -1}))
    writer.close()
    return pathlib.Path(out)


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import run_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="dataset directory (LeRobot layout); OUT/summary.json beside "
                    "(with --from: the directory of summary.json alone)")
    ap.add_argument("--from", dest="source", help="score an existing benchmark dataset (written by this command) "
                    "instead of generating one; the generation flags are then ignored")
    ap.add_argument("--per-category", type=int, default=NearMissConfig.per_category)
    ap.add_argument("--size", action="append", default=[], metavar="CATEGORY=N", help="windows of one category "
                    "instead of --per-category (repeat), e.g. correct=200 for more successes")
    ap.add_argument("--categories", default=",".join(CATEGORIES))
    ap.add_argument("--image-size", type=int, default=NearMissConfig.image_size, help="px, square")
    ap.add_argument("--seed", type=int, default=NearMissConfig.seed)
    ap.add_argument("--shift", default="none", choices=list(SHIFTS), help="RQ4: every window under this appearance "
                    "shift (light, camera pose, colours; per window), the physics and labels unchanged")
    ap.add_argument("--sitting", type=int, default=NearMissConfig.sitting, help="render every window in the scene "
                    "of demo-collection sitting N (light, camera jitter, colours of `irr-jax demos`' session N, "
                    "default seed): 4 is the demos' held-out sitting, 5 and up sittings no demo was recorded in; "
                    "-1: the cell's default scene")
    ap.add_argument("--camera", default="third_person", choices=CAMERAS, help="the camera that sees the windows: "
                    "the policy's third-person view or the wrist camera (a second view; score it with a bank of "
                    "wrist-camera demos)")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--policy", help="score with IRR: the visual policy whose frozen encoder is phi")
    ap.add_argument("--bank", action="append", default=[], help="NAME=PATH of a bank with tau and eta (repeat)")
    ap.add_argument("--k", type=int, default=5)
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
            if pathlib.Path(args.out).resolve() == pathlib.Path(args.source).resolve():
                raise ValueError(f"--out {args.out} is the --from dataset: its summary.json (the generation's) "
                                 "would be overwritten; give another directory")
            windows = read_dataset(args.source, cfg.categories if args.categories != ",".join(CATEGORIES) else None)
            pathlib.Path(args.out).mkdir(parents=True, exist_ok=True)
            summary = {"source": str(args.source), "categories": summarize(windows), "read_s": time.perf_counter() - t0}
        else:
            windows = generate(cfg)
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
            summary["irr"] = score_irr(windows, phi, banks, args.k, scores_out=scores)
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
