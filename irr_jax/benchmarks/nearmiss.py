"""RQ1's near-miss benchmark: labelled terminal windows from scripted executions with controlled deviations.

    irr-jax nearmiss --out data/nearmiss --per-category 100                             # LeRobot layout + JSON
    irr-jax nearmiss ... --policy assets/policies/visual_pi0 \
        --bank positive=runs/banks/pi0_g4 --bank calibrated=runs/banks/pi0_g4_cal                # + IRR's FPR
    windows = generate(NearMissConfig(per_category=8))                                  # in memory

The categories (`irr_jax.benchmarks.categories`: the expert made to miss in one controlled way each) run on freshly
sampled training layouts (never the validation or evaluation sets). Labels come from the simulator's verdict on every
window frame (`success`, `cause`), never from the intent; the category records the intent, and what happened is
recorded beside it (the cube's final offset from the container centre and its height). Windows are rendered
afterwards from the recorded window qpos (`render_windows`).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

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
from irr_jax.envs.config import TABLE_HEIGHT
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
                                cfg.elsewhere_distance_m, region, cfg.batch)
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
    from irr_jax.envs.config import NUM_TASK_IDS
    from irr_jax.rewards.metrics import acceptance, auc, auc_by_task, auc_interval
    from irr_jax.rewards.terminal import irr_bank_reward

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


def score_views(views: dict[str, dict], phi, banks: dict, paths: dict, k: int = 5, scores_out: dict | None = None
                ) -> dict:
    """`score_irr` with each bank on the windows of the camera its endpoints were seen by (its report's camera;
    views: {camera: windows}, the same episodes), merged into one result: every bank a column of one table."""
    from irr_jax.experiments.reward_preparation import read_bank_report
    from irr_jax.rewards.demo_bank import bank_camera

    groups: dict[str, dict] = {}
    for name, bank in banks.items():
        groups.setdefault(bank_camera(read_bank_report(paths[name]), paths[name]), {})[name] = bank
    if missing := sorted(set(groups) - set(views)):
        raise ValueError(f"banks of the {missing} camera have no benchmark windows of that view (--from "
                         f"datasets: {sorted(views)})")
    out: dict = {}
    for camera, group in groups.items():
        part = score_irr(views[camera], phi, group, k, scores_out=scores_out)
        for c, row in part.pop("categories").items():
            have = out.setdefault("categories", {}).setdefault(c, row)
            if (have["windows"], have["successes"]) != (row["windows"], row["successes"]):
                raise ValueError(f"category {c}: the views' datasets disagree ({have['windows']} windows, "
                                 f"{have['successes']} successes vs {row['windows']}, {row['successes']}): "
                                 "they are not the same episodes")
            have.update(row)
        out.update(part)
        out.setdefault("cameras", {}).update({b: camera for b in group})
    return out


def dataset_camera(path) -> str:
    """The camera a benchmark dataset was rendered by (its generation config in meta/info.json)."""
    from irr_jax.data.dataset import DemoDataset

    extra = DemoDataset(path).info.get("irr_jax", {})
    cfg = extra.get("irr_jax", extra).get("nearmiss_config")  # the writer nests the benchmark's extra info once
    if cfg is None:
        raise ValueError(f"{path}: not a near-miss benchmark dataset (its info has no nearmiss_config)")
    return str(cfg.get("camera", "third_person"))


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
