"""Train the visual base policy pi_0 by imitation (L1 on 5-action chunks) from a demonstration dataset.

    irr-jax train-base --data data/demos --out runs/pi0                 # ~25 min on the 2-core CPU
    irr-jax train-base --data data/demos --out runs/pi0_50 --max-episodes 50    # data efficiency
    irr-jax train-base ... --resume                                     # continue a stopped run

Splits by session, as on a robot: the held-out `--val-sessions` give the validation loss that selects the
checkpoint (`OUT/policy`, the lowest validation loss); the rest train. Successful demonstrations are imitated
(failures stay in the dataset, labelled). Random-shift augmentation (+-4 px), AdamW with warm-up and cosine decay,
a progress bar, orbax checkpoints every epoch (`OUT/ckpt`, --resume continues), and at the end the combined
evaluation: the selected policy on the 50 validation layouts (the number to tune on) and, with --final-eval, once
on the 50 evaluation layouts. Writes OUT/summary.json and OUT/progress.jsonl.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from irr_jax.data import DemoDataset
from irr_jax.imitation.train_config import TrainConfig  # noqa: F401  (re-exported: train's config)
from irr_jax.imitation.training_rows import (  # noqa: F401  (chunk_targets, goal_offset_targets, tcp_yaw: re-exported)
    FIELDS,
    GRIPPER,
    WRIST_FIELD,
    chunk_targets,
    goal_offset_targets,
    load_rows,
    split,
    tcp_yaw,
    wrist_source,
)
from irr_jax.policies.visual import GOAL_OFFSET_SCALE, Normalization, VisualPolicy, VisualPolicyConfig
from irr_jax.progress import progress_bar


def _shift(images: jax.Array, key: jax.Array, pad: int) -> jax.Array:
    """Random translation by up to `pad` px per image (edge padding, then a crop)."""
    if pad == 0:
        return images
    b, h, w, c = images.shape
    padded = jnp.pad(images, ((0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
    off = jax.random.randint(key, (b, 2), 0, 2 * pad + 1)
    return jax.vmap(lambda im, o: jax.lax.dynamic_slice(im, (o[0], o[1], 0), (h, w, c)))(padded, off)


def train(data, out, cfg: TrainConfig | None = None, pcfg: VisualPolicyConfig | None = None,
          resume: bool = False, progress: bool = True, evaluate_layouts: tuple[str, ...] = ("validation",),
          wrist_data=None, relabelled=(), init=None, backbone=None) -> dict:
    """Train, select by validation loss, save OUT/policy, evaluate; returns the summary (also OUT/summary.json).
    With `pcfg.wrist`, the wrist frames come from `data` or `wrist_data` (see `wrist_source`). `relabelled`: .npz
    files of DAgger rows (`irr_jax.imitation.relabel`) trained on beside the demos' training rows (the normalization and
    the validation loss stay the demos'). `init`: a `VisualPolicy` (or its directory) of the same config to start
    from, its normalization kept (a DAgger round fine-tuning the previous round's policy)."""
    import orbax.checkpoint as ocp

    cfg = (cfg or TrainConfig()).validate()
    pcfg = pcfg or VisualPolicyConfig()
    out = pathlib.Path(out).absolute()
    out.mkdir(parents=True, exist_ok=True)
    ds = data if hasattr(data, "episode") else DemoDataset(data)  # a dataset directory or InMemoryDemos
    t0 = time.perf_counter()
    train_eps, val_eps = split(ds, cfg)
    wrist = wrist_source(ds, wrist_data) if pcfg.wrist else None
    if wrist_data is not None and not pcfg.wrist:
        raise ValueError("wrist_data given but VisualPolicyConfig.wrist is False (--wrist)")
    fields = FIELDS + ((WRIST_FIELD,) if pcfg.wrist else ())
    tr = load_rows(ds, train_eps, pcfg.horizon, pcfg.task_dim, wrist)
    va = load_rows(ds, val_eps, pcfg.horizon, pcfg.task_dim, wrist)
    if tr["frames"].shape[1] != pcfg.image_size:
        raise ValueError(f"{ds.root}: frames are {tr['frames'].shape[1]} px; encoder {pcfg.encoder} takes "
                         f"{pcfg.image_size} px (collect at that size)")
    acts = tr["target"][:, 0]
    norm = Normalization(tr["state"].mean(0), tr["state"].std(0) + 1e-3, acts.mean(0), acts.std(0) + 1e-3)
    start = None
    if init is not None:
        start = init if isinstance(init, VisualPolicy) else VisualPolicy.load(init)
        if start.config != pcfg:
            diff = {f.name: (getattr(start.config, f.name), getattr(pcfg, f.name))
                    for f in dataclasses.fields(pcfg) if getattr(start.config, f.name) != getattr(pcfg, f.name)}
            raise ValueError(f"init policy's config differs from this run's (field: (init, run)): {diff}")
        norm = start.norm
    backbone_enc = None
    if backbone is not None:
        if start is not None:
            raise ValueError("give --init or --backbone, not both (an init policy already has its encoder)")
        from irr_jax.pretraining.masked_modeling import load_backbone

        backbone_enc, backbone_params, backbone_meta = load_backbone(backbone)
        if backbone_meta["encoder"] != pcfg.encoder:
            raise ValueError(f"backbone {backbone} is a {backbone_meta['encoder']}; this run's encoder is "
                             f"{pcfg.encoder} (pass --encoder {backbone_meta['encoder']})")
    demo_rows = len(tr["frames"])
    provenance = {"relabelled": [str(p) for p in relabelled],
                  "init": None if init is None else str(init) if not isinstance(init, VisualPolicy) else "given",
                  "backbone": None if backbone is None else {
                      "path": str(backbone), "encoder_params_hash": backbone_meta["encoder_params_hash"],
                      "weights_sha256": backbone_meta["weights_sha256"]},
                  "privileged_relabels": sum(_relabelled_rows(p) for p in relabelled)}
    used = sorted(train_eps + val_eps) if cfg.max_episodes is not None else range(ds.num_episodes)
    lengths = [int(ds.episodes[e]["length"]) for e in used]
    provenance["human_effort"] = {  # what a person did for this policy (irr_jax.experiments.effort_ledger)
        "demonstrations": len(lengths), "demo_mean_s": float(np.mean(lengths)) / float(ds.fps),
        "relabelled_states": provenance["privileged_relabels"] + _inherited(start, "relabelled_states"),
        "relabel_rollouts": sum(_relabel_rollouts(p) for p in relabelled) + _inherited(start, "relabel_rollouts")}
    if relabelled:
        from irr_jax.imitation.relabel import load_relabelled

        extra = [load_relabelled(path, pcfg.wrist, pcfg.task_dim) for path in relabelled]
        for r, path in zip(extra, relabelled, strict=True):
            if r["frames"].shape[1:] != tr["frames"].shape[1:] or r["target"].shape[1:] != tr["target"].shape[1:]:
                raise ValueError(f"{path}: frames {r['frames'].shape[1:]} and targets {r['target'].shape[1:]}; the "
                                 f"demos' are {tr['frames'].shape[1:]} and {tr['target'].shape[1:]}")
        tr = {k: np.concatenate([tr[k]] + [r.pop(k) for r in extra]) for k in fields}
        del extra
    policy = VisualPolicy(pcfg, {}, norm)
    if len(tr["frames"]) < cfg.batch_size:
        raise ValueError(f"{len(tr['frames'])} training rows is fewer than one batch ({cfg.batch_size})")
    steps_per_epoch = len(tr["frames"]) // cfg.batch_size
    if cfg.steps:
        epochs = max(1, round(cfg.steps / steps_per_epoch))
        cfg = dataclasses.replace(cfg, epochs=epochs, time_budget_s=0.0, val_every=max(1, epochs // 8))
    schedule = optax.warmup_cosine_decay_schedule(0.0, cfg.learning_rate, cfg.warmup_steps,
                                                  max(cfg.warmup_steps + 1, cfg.epochs * steps_per_epoch))
    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adamw(schedule, weight_decay=cfg.weight_decay))
    if cfg.encoder_lr_scale != 1.0:  # the encoder's updates scaled after Adam's normalization (a slower encoder)
        opt = optax.chain(opt, optax.masked(optax.scale(cfg.encoder_lr_scale),
                                            lambda p: {k: jax.tree.map(lambda _, e=(k == "encoder"): e, v)
                                                       for k, v in p.items()}))
    target_n = lambda t: (t - norm.action_mean) / norm.action_std

    def losses(params, images, state, task, target, offsets, wrist_images=None, noise_key=None, weighted=False):
        """(action L1 on normalized chunks, goal-offset L1 in 0.1 m or 0 without the offset head). With
        `control_noise_m` (training only: noise_key), control is taught on the hindsight labels plus Gaussian
        noise, not on perception's own training-set predictions, which it would learn to lean on. `weighted`
        (the training loss): the gripper channel's L1 counts `gripper_weight` times (validation stays plain)."""
        given = None
        if noise_key is not None and pcfg.goal_offsets and pcfg.act_on_offsets:
            given = offsets + jax.random.normal(noise_key, offsets.shape) * (cfg.control_noise_m / GOAL_OFFSET_SCALE)
        chunk, pred = policy.apply_with_offsets(params, images, state, task, given, wrist_images)
        off = jnp.zeros(()) if pred is None else jnp.abs(pred - offsets).mean()
        err = jnp.abs(chunk - target_n(target))
        act = err.mean()
        if weighted and cfg.gripper_weight != 1.0:
            act = act + (cfg.gripper_weight - 1.0) * err[..., GRIPPER].mean() / err.shape[-1]
        return act, off

    def loss(params, *batch, noise_key=None):
        act, off = losses(params, *batch, noise_key=noise_key, weighted=True)
        return act + cfg.offset_weight * off

    n_train = len(tr["frames"])
    train_dev = {k: jnp.asarray(tr.pop(k)) for k in fields}  # on the accelerator once; batches are gathered there
    del tr  # (the host's copy: the DAgger rounds' rows are gigabytes)
    val_dev = {k: jnp.asarray(va[k]) for k in fields}

    @functools.partial(jax.jit, donate_argnums=(0, 1))
    def step(params, opt_state, data, rows, n):
        """One optimizer step on the rows `rows` of `data` (gathered on the device); n: the global step number
        (the augmentation's key). One call per step: XLA's CPU backend runs a scan over steps ~3x slower."""
        batch = {k: v[rows] for k, v in data.items()}
        # a third key only with the second view: a one-view run draws the same shifts as before it existed (the
        # shipped checkpoints' commands reproduce them)
        keys = jax.random.split(jax.random.fold_in(key, n), 3 if pcfg.wrist else 2)
        k_shift, k_noise = keys[0], keys[1]
        images = _shift(batch["frames"], k_shift, cfg.shift_px)
        wrist_images = _shift(batch[WRIST_FIELD], keys[2], cfg.shift_px) if pcfg.wrist else None
        value, grads = jax.value_and_grad(loss)(params, images, *(batch[k] for k in FIELDS[1:]), wrist_images,
                                                noise_key=k_noise if cfg.control_noise_m > 0 else None)
        updates, opt_state = opt.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, value

    eval_loss = jax.jit(losses)
    key = jax.random.PRNGKey(cfg.seed)
    params = (VisualPolicy.init_params(pcfg, jax.random.fold_in(key, 1)) if start is None
              else jax.tree.map(jnp.array, start.params))  # a copy: the step donates its parameters
    if backbone_enc is not None:
        params["encoder"] = jax.tree.map(jnp.array, backbone_params)
    state = {"params": params, "opt": opt.init(params), "epoch": 0, "best": float("inf")}
    mgr = ocp.CheckpointManager(out / "ckpt", options=ocp.CheckpointManagerOptions(max_to_keep=2, create=True))
    rows = []
    if resume and mgr.latest_step() is not None:
        state = mgr.restore(mgr.latest_step(), args=ocp.args.StandardRestore(state))
        rows = [json.loads(line) for line in (out / "progress.jsonl").read_text().splitlines() if line.strip()]
        t0 -= rows[-1]["wall_s"] if rows else 0.0
    rng = np.random.default_rng(cfg.seed + int(state["epoch"]))
    bar = progress_bar(cfg.epochs * steps_per_epoch, "step", progress, int(state["epoch"]) * steps_per_epoch)
    with open(out / "progress.jsonl", "a" if resume else "w") as log:
        for epoch in range(int(state["epoch"]), cfg.epochs):
            order = rng.permutation(n_train)[: steps_per_epoch * cfg.batch_size]
            order = jnp.asarray(np.sort(order.reshape(steps_per_epoch, cfg.batch_size), axis=1))
            step_losses = []
            for i in range(steps_per_epoch):  # no host sync inside the epoch: the losses stay on the device
                state["params"], state["opt"], value = step(state["params"], state["opt"], train_dev, order[i],
                                                            epoch * steps_per_epoch + i)
                step_losses.append(value)
                bar(1)
            over = 0 < cfg.time_budget_s < time.perf_counter() - t0
            if (epoch + 1) % cfg.val_every and epoch + 1 < cfg.epochs and not over:
                continue
            val, val_off = _mean_loss(eval_loss, state["params"], val_dev, cfg.batch_size, fields)
            row = {"epoch": epoch + 1, "train_loss": float(jnp.stack(step_losses).mean()), "val_l1": val,
                   "val_offset_l1": val_off, "wall_s": time.perf_counter() - t0}
            if val < state["best"]:
                state["best"] = val
                VisualPolicy(pcfg, state["params"], norm).save(out / "policy", {**_made(ds.root, cfg, epoch + 1, val),
                                                                    **provenance})
                row["best"] = True
            state["epoch"] = epoch + 1
            mgr.save(epoch + 1, args=ocp.args.StandardSave(state))
            mgr.wait_until_finished()
            log.write(json.dumps(row) + "\n")
            log.flush()
            rows.append(row)
            if 0 < cfg.time_budget_s < row["wall_s"]:
                break
    bar(None)
    summary = {"train_episodes": len(train_eps), "val_episodes": len(val_eps), "train_frames": demo_rows,
               "relabelled_rows": n_train - demo_rows,
               **provenance,
               "epochs": int(state["epoch"]), "steps": int(state["epoch"]) * steps_per_epoch,
               "best_val_l1": state["best"], "train_wall_s": rows[-1]["wall_s"],
               "policy": str(out / "policy"), "config": dataclasses.asdict(cfg)}
    best = VisualPolicy.load(out / "policy")
    for layouts in evaluate_layouts:
        summary[f"{layouts}_eval"] = evaluate_policy(best, layouts)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def evaluate_policy(policy: VisualPolicy, split: str = "validation", seed: int = 0, task: str = "cube_to_container"
                    ) -> dict:
    """The 50-layout protocol for the visual policy (the env renders at the policy's resolution)."""
    from irr_jax.envs import make
    from irr_jax.evaluation import evaluate

    env = make(task, **policy.env_overrides)
    return evaluate(policy, env=env, split=split, seed=seed)


def _mean_loss(fn, params, rows, batch, fields=FIELDS) -> tuple[float, float]:
    """The validation (action L1, goal-offset L1) over whole batches (one compiled shape)."""
    vals, n = [], len(rows["frames"])
    for i in range(0, n - batch + 1, batch):
        vals.append(jnp.stack(fn(params, *(rows[k][i:i + batch] for k in fields))))
    if not vals:
        raise ValueError(f"validation set of {n} rows is smaller than one batch ({batch})")
    act, off = np.asarray(jnp.stack(vals).mean(0))
    return float(act), float(off)


def _inherited(start, key: str) -> int:
    """The init policy's own count of `key` in its human_effort record (a DAgger round adds to its parent's)."""
    return int(((start.meta if start is not None else {}).get("human_effort") or {}).get(key, 0))


def _relabel_rollouts(path) -> int:
    """How many of the policy's own rollouts (each a reset of a real cell) a relabelled .npz came from."""
    with np.load(path) as z:
        return int(json.loads(str(z["summary"])).get("episodes", 0)) if "summary" in z.files else 0


def _relabelled_rows(path) -> int:
    """How many DAgger rows (states labelled by the privileged expert) a relabelled .npz holds."""
    with np.load(path) as z:
        return int(z["state"].shape[0])


def _made(data, cfg: TrainConfig, epoch: int, val: float) -> dict:
    return {"trained_on": str(data), "train_config": dataclasses.asdict(cfg), "epoch": epoch, "val_l1": val,
            "command": "irr-jax train-base " + " ".join(sys.argv[1:])}
