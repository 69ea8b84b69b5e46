"""Self-supervised pretraining of an `irr_jax.encoders` ViT by masked image modelling on rendered scenes of the cell.

    summary = pretrain(PretrainConfig(encoder="vit_cell96_p12_medium", steps=3000), "runs/backbone")
    encoder, params = load_backbone("runs/backbone/backbone")      # the frozen backbone, hash-checked

Each step draws `batch_scenes` fresh scenes (`irr_jax.pretraining.scenes`: every layout, light, colour, camera
pose, cube placement and arm pose the sampler knows), renders them from both cameras on the device, hides a random
`mask_ratio` of each image's patches behind a learned mask token and regresses the hidden patches' pixels, each
patch normalized by its own mean and variance (MAE's target, SimMIM's single linear head on the encoder's output).
No label enters: the sampler's labels serve the probes (`irr_jax.pretraining.probes`) only. The backbone written is
the ViT without its mask token and pixel head, in the encoder's own parameter layout: `VisualPolicy` starts from it
(`irr-jax train-base --backbone DIR`) and phi is then its fine-tuned copy.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import pathlib
import time

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from irr_jax.encoders import create, params_hash
from irr_jax.encoders.loading import load_native_like, read_weights_meta, save_native
from irr_jax.encoders.vit import ViT, ViTConfig
from irr_jax.pretraining.scenes import SceneSampler, SceneSamplerConfig

FORMAT = "irr_jax.backbone/1"
META, WEIGHTS = "backbone.json", "backbone.safetensors"


@dataclasses.dataclass(frozen=True)
class PretrainConfig:
    encoder: str = "vit_cell96_p12_medium"  # a single-branch `irr_jax.encoders` preset
    steps: int = 3000
    batch_scenes: int = 128  # scenes per step; each gives one image per camera of the sampler
    learning_rate: float = 1e-3  # peak, after a linear warm-up, cosine decay to 0
    warmup_steps: int = 200
    weight_decay: float = 0.05
    mask_ratio: float = 0.6  # fraction of each image's patches hidden
    time_budget_s: float = 0.0  # > 0: stop after the step that crosses it (the schedule stays the planned one)
    log_every: int = 100  # steps between progress rows and backbone saves
    seed: int = 0
    sampler: SceneSamplerConfig = SceneSamplerConfig()

    def validate(self) -> PretrainConfig:
        if len(create(self.encoder).branches) != 1:
            raise ValueError(f"pretraining takes a single-branch encoder preset; {self.encoder} has "
                             f"{len(create(self.encoder).branches)}")
        if self.steps < 1 or self.batch_scenes < 1 or self.log_every < 1:
            raise ValueError(f"steps ({self.steps}), batch_scenes ({self.batch_scenes}) and log_every "
                             f"({self.log_every}) must be >= 1")
        if not 0.0 < self.mask_ratio < 1.0:
            raise ValueError(f"mask_ratio must be in (0, 1), got {self.mask_ratio}")
        if self.time_budget_s < 0:
            raise ValueError(f"time_budget_s must be >= 0, got {self.time_budget_s}")
        return self


class MaskedImageModel(nn.Module):
    """The backbone ViT ("dino", the encoder's branch name) and a linear pixel head on its patch tokens."""

    cfg: ViTConfig

    @nn.compact
    def __call__(self, pixels, mask):
        tokens, _ = ViT(self.cfg, name="dino")(pixels, mask)
        return nn.Dense(self.cfg.patch * self.cfg.patch * self.cfg.channels, name="pixel_head")(
            tokens[:, self.cfg.num_prefix:])


def patchify(pixels: jax.Array, patch: int) -> jax.Array:
    """[B, H, W, C] -> [B, (H / patch) * (W / patch), patch * patch * C], patches row-major as the ViT's tokens."""
    b, h, w, c = pixels.shape
    x = pixels.reshape(b, h // patch, patch, w // patch, patch, c).transpose(0, 1, 3, 2, 4, 5)
    return x.reshape(b, (h // patch) * (w // patch), patch * patch * c)


def random_mask(key: jax.Array, batch: int, tokens: int, ratio: float) -> jax.Array:
    """[batch, tokens] bool with exactly round(ratio * tokens) True per row, uniformly placed."""
    hidden = max(1, min(tokens - 1, round(ratio * tokens)))
    ranks = jnp.argsort(jnp.argsort(jax.random.uniform(key, (batch, tokens)), axis=1), axis=1)
    return ranks < hidden


def masked_pixel_loss(pred: jax.Array, pixels: jax.Array, mask: jax.Array, patch: int) -> jax.Array:
    """Mean squared error on the hidden patches, each target patch normalized to zero mean and unit variance."""
    target = patchify(pixels, patch)
    mean, var = target.mean(-1, keepdims=True), target.var(-1, keepdims=True)
    err = ((pred - (target - mean) / jnp.sqrt(var + 1e-6)) ** 2).mean(-1)
    return (err * mask).sum() / jnp.maximum(mask.sum(), 1)


def backbone_params(mim_params: dict) -> dict:
    """The encoder's params ({"dino": ViT params}) of a masked-image model's: mask token and pixel head dropped."""
    return {"dino": {k: v for k, v in mim_params["dino"].items() if k != "mask_token"}}


def pretrain(cfg: PretrainConfig, out, progress: bool = True, sampler: SceneSampler | None = None) -> dict:
    """Run the pretraining, write OUT/backbone (every `log_every` steps and at the end) and OUT/progress.jsonl;
    returns the summary (also OUT/summary.json)."""
    from irr_jax.progress import progress_bar

    cfg = cfg.validate()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    enc = create(cfg.encoder)
    vcfg = enc.branches[0][1]
    sampler = sampler or SceneSampler(cfg.sampler)
    model = MaskedImageModel(vcfg)
    tokens = vcfg.grid * vcfg.grid
    key = jax.random.PRNGKey(cfg.seed)
    params = model.init(jax.random.fold_in(key, 1), jnp.zeros((1, vcfg.image, vcfg.image, 3)),
                        jnp.zeros((1, tokens), bool))["params"]
    schedule = optax.warmup_cosine_decay_schedule(0.0, cfg.learning_rate, cfg.warmup_steps,
                                                  max(cfg.warmup_steps + 1, cfg.steps))
    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adamw(schedule, weight_decay=cfg.weight_decay))
    opt_state = opt.init(params)

    @functools.partial(jax.jit, donate_argnums=(0, 1))
    def step(params, opt_state, n):
        k_scene, k_mask = jax.random.split(jax.random.fold_in(key, n))
        batch = sampler.sample(jax.random.split(k_scene, cfg.batch_scenes))
        images = jnp.concatenate([batch[cam] for cam in cfg.sampler.cameras], 0)
        pixels = enc.preprocess(images)
        mask = random_mask(k_mask, pixels.shape[0], tokens, cfg.mask_ratio)
        loss_fn = lambda p: masked_pixel_loss(model.apply({"params": p}, pixels, mask), pixels, mask, vcfg.patch)
        value, grads = jax.value_and_grad(loss_fn)(params)
        updates, opt_state = opt.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, value

    t0 = time.perf_counter()
    bar = progress_bar(cfg.steps, "step", progress)
    losses, rows, done = [], [], 0
    with open(out / "progress.jsonl", "w") as log:
        for n in range(cfg.steps):
            params, opt_state, value = step(params, opt_state, n)
            losses.append(value)
            done = n + 1
            bar(1)
            over = 0 < cfg.time_budget_s < time.perf_counter() - t0
            if done % cfg.log_every == 0 or done == cfg.steps or over:
                loss = float(jnp.stack(losses).mean())
                losses = []
                if not np.isfinite(loss):
                    raise FloatingPointError(f"pretraining loss is {loss} at step {done}: the run diverged")
                row = {"step": done, "loss": loss, "wall_s": time.perf_counter() - t0,
                       "images": done * cfg.batch_scenes * len(cfg.sampler.cameras)}
                rows.append(row)
                log.write(json.dumps(row) + "\n")
                log.flush()
                save_backbone(backbone_params(params), out / "backbone", cfg, row)
            if over:
                break
    bar(None)
    summary = {"steps": done, "images_seen": done * cfg.batch_scenes * len(cfg.sampler.cameras),
               "final_loss": rows[-1]["loss"], "first_loss": rows[0]["loss"], "wall_s": rows[-1]["wall_s"],
               "backbone": str(out / "backbone"), "encoder": cfg.encoder,
               "params_hash": params_hash(backbone_params(params)), "config": _config_json(cfg)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _config_json(cfg: PretrainConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def save_backbone(params: dict, directory, cfg: PretrainConfig, row: dict) -> None:
    """Write DIR/backbone.safetensors and DIR/backbone.json (encoder preset, params hash, SHA-256, how it was made);
    the JSON last, so a reader never sees a hash of a half-written file."""
    d = pathlib.Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / (WEIGHTS + ".tmp")
    save_native(params, tmp)
    tmp.replace(d / WEIGHTS)
    meta = {"format": FORMAT, "encoder": cfg.encoder, "encoder_params_hash": params_hash(params),
            "weights_sha256": hashlib.sha256((d / WEIGHTS).read_bytes()).hexdigest(),
            "objective": f"masked image modelling: {cfg.mask_ratio:.0%} of patches hidden, normalized-pixel MSE",
            "steps": row["step"], "images_seen": row["images"], "loss": row["loss"],
            "pretrain_config": _config_json(cfg)}
    (d / META).write_text(json.dumps(meta, indent=2) + "\n")


def load_backbone(directory) -> tuple:
    """(Encoder, params) of a backbone directory, its SHA-256 and parameter hash checked."""
    meta = read_weights_meta(directory, META, WEIGHTS, FORMAT, "a backbone directory")
    enc = create(meta["encoder"])
    like = jax.eval_shape(enc.init, jax.random.PRNGKey(0))
    params = load_native_like(pathlib.Path(directory) / WEIGHTS, like)
    if params_hash(params) != meta["encoder_params_hash"]:
        raise ValueError(f"{directory}: parameter hash {params_hash(params)} differs from {META}'s "
                         f"{meta['encoder_params_hash']}")
    return enc, params, meta
