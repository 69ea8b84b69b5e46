"""VIP, an external visual reward not derived from pi_0: a goal-embedding distance learned from demo videos alone.

    enc = train_vip(videos, lengths, VIPConfig(steps=3000), key)   # the VIP objective on the demos' frames
    enc.save("runs/vip"); enc = VIPEncoder.load("runs/vip")          # safetensors + JSON (config, goal, report)
    reward = vip_terminal_reward(enc)                                 # r_T for the residual learner

VIP (Ma et al., arXiv 2210.00030; `../shared/reference/external_rewards.md`): an encoder phi_v whose negative
embedding distance V(o; g) = -||phi_v(o) - phi_v(g)|| is a goal-conditioned value, trained by the dual objective

    L = (1 - gamma) E[d(o_s, g)] + log E[exp(1 + gamma d(o_{t+1}, g) - d(o_t, g))] + l1 E|phi| + l2 E||phi||

on segments of demonstration videos (start s, goal k > s, t in [s, k), t+1 clipped to k; the reward of every step
is -1). Nothing of pi_0 or its encoder phi is used: a separate, small CNN on the same demo frames, trained from
scratch (no pretrained weights are reachable here; a user's own weights load by path with `VIPEncoder.load`).
The reward form is VIP's goal distance: the goal embedding g is the mean embedding of the training demos' final
frames and r_T = q_T * clip(1 - d(o_T, g) / d_start, 0, 1), with o_T the episode's last window frame and d_start
the training demos' median first-frame distance (0 at a typical start, 1 at the goal; q_T = 0 after an abort).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import time
from collections.abc import Callable

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from irr_jax.encoders.loading import load_native_like, read_weights_meta, save_native

FORMAT = "irr_jax.vip_encoder/1"


@dataclasses.dataclass(frozen=True)
class VIPConfig:
    image_size: int = 64  # px: frames are resized to this square before the encoder
    channels: tuple[int, ...] = (32, 64, 64, 64)  # 3 x 3 stride-2 convolutions
    dim: int = 64  # embedding size
    gamma: float = 0.98
    learning_rate: float = 1e-4  # Adam
    batch_size: int = 32  # segments per step (4 frames each)
    steps: int = 3000
    l1: float = 1e-3  # weight of E|phi| (the released VIP's)
    l2: float = 1e-3  # weight of E||phi||
    shift: int = 4  # px: random shift (edge pad + crop) shared by a segment's frames
    first_last: float = 0.25  # share of segments that run from a demo's first frame to its last
    holdout: float = 0.1  # share of demos held out to check that d falls along them

    def __post_init__(self):
        if self.image_size < 8 or self.dim < 1 or not self.channels:
            raise ValueError(f"image_size must be >= 8 px, dim >= 1 and channels non-empty, got {self}")
        if not 0 < self.gamma < 1:
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma}")
        if self.batch_size < 2 or self.steps < 1:
            raise ValueError(f"batch_size must be >= 2 and steps >= 1, got {self.batch_size}, {self.steps}")
        if not 0 <= self.first_last <= 1 or not 0 <= self.holdout < 1:
            raise ValueError(f"first_last must be in [0, 1] and holdout in [0, 1), got {self.first_last}, "
                             f"{self.holdout}")


class VIPNet(nn.Module):
    """uint8 images [..., H, W, 3] -> embeddings [..., dim] (resized to image_size, scaled to [-0.5, 0.5])."""

    config: VIPConfig

    @nn.compact
    def __call__(self, images):
        c = self.config
        lead = images.shape[:-3]
        x = images.reshape((-1,) + images.shape[-3:]).astype(jnp.float32) / 255.0 - 0.5
        if x.shape[1:3] != (c.image_size, c.image_size):
            x = jax.image.resize(x, (x.shape[0], c.image_size, c.image_size, 3), "linear")
        for i, ch in enumerate(c.channels):
            x = nn.relu(nn.Conv(ch, (3, 3), strides=(2, 2), padding="SAME", name=f"conv_{i}")(x))
        x = nn.Dense(c.dim, name="out")(x.reshape(x.shape[0], -1))
        return x.reshape(lead + (c.dim,))


def _norm(x: jax.Array) -> jax.Array:
    """||x|| over the last axis with a finite gradient at 0 (t+1 is often the goal itself: d = 0 there)."""
    return jnp.sqrt(jnp.maximum(jnp.sum(x * x, axis=-1), 1e-12))


def vip_loss(emb_start, emb_goal, emb_t, emb_next, gamma: float, l1: float = 0.0, l2: float = 0.0) -> tuple:
    """VIP's objective on embeddings [B, D] of a batch of segments (start, goal, t, t+1). Returns (loss, parts)."""
    d = lambda a: _norm(a - emb_goal)  # noqa: E731
    d_start, d_t, d_next = d(emb_start), d(emb_t), d(emb_next)
    value_term = (1 - gamma) * d_start.mean()
    b = d_t.shape[0]
    dual_term = jax.nn.logsumexp(1.0 + gamma * d_next - d_t) - jnp.log(b)  # log of the batch mean
    everything = jnp.concatenate([emb_start, emb_goal, emb_t, emb_next])
    reg = l1 * jnp.abs(everything).sum(-1).mean() + l2 * _norm(everything).mean()
    return value_term + dual_term + reg, {"value": value_term, "dual": dual_term, "d_start": d_start.mean()}


def sample_segments(key, lengths: jax.Array, batch: int, first_last: float) -> jax.Array:
    """Frame indices [4, B] (start, goal, t, t+1) and episodes [B] of `batch` random demo segments.

    Episode uniform; s ~ U[0, T-2], goal k ~ U[s+1, T-1], t ~ U[s, k-1], t+1 (<= k); with probability first_last
    the segment is the whole demo (s = 0, k = T-1)."""
    k_e, k_s, k_k, k_t, k_f = jax.random.split(key, 5)
    ep = jax.random.randint(k_e, (batch,), 0, lengths.shape[0])
    n = lengths[ep]
    u = lambda k: jax.random.uniform(k, (batch,))  # noqa: E731
    s = jnp.floor(u(k_s) * (n - 1)).astype(jnp.int32)
    g = s + 1 + jnp.floor(u(k_k) * (n - 1 - s)).astype(jnp.int32)
    whole = u(k_f) < first_last
    s, g = jnp.where(whole, 0, s), jnp.where(whole, n - 1, g)
    t = s + jnp.floor(u(k_t) * (g - s)).astype(jnp.int32)
    idx = jnp.stack([s, g, t, jnp.minimum(t + 1, g)])
    return jnp.minimum(idx, n - 1), ep


def _shift(key, frames, pad: int):
    """frames [4, B, H, W, 3]: one random crop of the edge-padded images per segment (all 4 frames alike)."""
    if pad == 0:
        return frames
    _, b, h, w, _ = frames.shape
    padded = jnp.pad(frames, ((0, 0), (0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
    off = jax.random.randint(key, (b, 2), 0, 2 * pad + 1)
    crop = lambda seg, o: jax.lax.dynamic_slice(seg, (0, o[0], o[1], 0), (4, h, w, 3))  # noqa: E731
    return jax.vmap(crop, in_axes=(1, 0), out_axes=1)(padded, off)


@dataclasses.dataclass(frozen=True)
class VIPEncoder:
    """A trained VIP encoder, its goal embedding and start distance (the reward's scale), and how it was made."""

    config: VIPConfig
    params: dict
    goal: np.ndarray  # [dim]: mean embedding of the training demos' final frames
    d_start: float  # median distance of the training demos' first frames to the goal
    report: dict

    def embed(self, images: jax.Array) -> jax.Array:
        return VIPNet(self.config).apply(self.params, images)

    def save(self, directory) -> pathlib.Path:
        d = pathlib.Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        save_native(self.params, d / "vip.safetensors")
        meta = {"format": FORMAT, "config": dataclasses.asdict(self.config), "goal": np.asarray(self.goal).tolist(),
                "d_start": float(self.d_start), "report": self.report,
                "weights_sha256": hashlib.sha256((d / "vip.safetensors").read_bytes()).hexdigest()}
        (d / "vip.json").write_text(json.dumps(meta, indent=2) + "\n")
        return d

    @classmethod
    def load(cls, directory) -> VIPEncoder:
        d = pathlib.Path(directory)
        meta = read_weights_meta(d, "vip.json", "vip.safetensors", FORMAT,
                                 "a VIP encoder directory (`irr-jax train-vip`)")
        c = dict(meta["config"])
        config = VIPConfig(**{**c, "channels": tuple(c["channels"])})
        like = jax.eval_shape(lambda: _init(config, jax.random.PRNGKey(0)))
        params = load_native_like(d / "vip.safetensors", like)
        return cls(config, params, np.asarray(meta["goal"], np.float32), float(meta["d_start"]), meta["report"])


def _init(config: VIPConfig, key) -> dict:
    return VIPNet(config).init(key, jnp.zeros((1, config.image_size, config.image_size, 3), jnp.uint8))


def _embed_all(apply, params, videos: np.ndarray, lengths: np.ndarray, chunk: int = 256) -> list[np.ndarray]:
    """Each demo's frame embeddings [T_i, dim] (host loop over fixed-size chunks of one compiled call)."""
    flat = np.concatenate([videos[i, :n] for i, n in enumerate(lengths)])
    pad = -len(flat) % chunk
    flat = np.concatenate([flat, np.zeros((pad,) + flat.shape[1:], flat.dtype)])
    f = jax.jit(apply)
    emb = np.concatenate([np.asarray(f(params, flat[i:i + chunk])) for i in range(0, len(flat), chunk)])
    return np.split(emb[:len(emb) - pad], np.cumsum(lengths)[:-1])


def _falls_along(embs: list[np.ndarray]) -> dict:
    """On held-out demos: d(o_t, own final frame) against time to go (Spearman), and how often d falls per step."""
    rank = lambda x: np.argsort(np.argsort(x)).astype(float)  # noqa: E731  (distances carry no ties)
    rho, falls = [], []
    for e in embs:
        d = np.linalg.norm(e - e[-1], axis=-1)
        if len(d) > 2:
            rho.append(np.corrcoef(rank(d), np.arange(len(d))[::-1])[0, 1])  # Spearman: Pearson of the ranks
        falls.append(np.mean(np.diff(d) < 0))
    return {"demos": len(embs), "spearman_d_vs_time_to_go": float(np.mean(rho)) if rho else None,
            "fraction_of_steps_d_falls": float(np.mean(falls))}


def train_vip(videos: np.ndarray, lengths: np.ndarray, config: VIPConfig, key: jax.Array,
              progress: Callable[[int, dict], None] | None = None, log_every: int = 50) -> VIPEncoder:
    """Train the VIP objective on demo videos uint8 [E, T, H, W, 3] (padded; lengths [E], each >= 2).

    The last `holdout` share of demos (at least one when holdout > 0) is held out: their frames never enter a
    step, and the report says how well d follows their progress. Returns the encoder with its goal (the training
    demos' mean final-frame embedding), d_start and report (steps, wall clock, loss curve, held-out check)."""
    videos, lengths = np.asarray(videos), np.asarray(lengths, np.int32)
    if videos.ndim != 5 or videos.shape[-1] != 3 or videos.dtype != np.uint8:
        raise ValueError(f"videos must be uint8 [E, T, H, W, 3], got {videos.dtype} {videos.shape}")
    if lengths.shape != (videos.shape[0],) or lengths.min() < 2 or lengths.max() > videos.shape[1]:
        raise ValueError(f"lengths must be [E] in 2..{videos.shape[1]}, got {lengths.tolist()[:8]}...")
    e = len(lengths)
    n_hold = max(1, round(config.holdout * e)) if config.holdout > 0 else 0
    if e - n_hold < 1:
        raise ValueError(f"{e} demos leave none to train on after holding out {n_hold}")
    train_v, train_n = jnp.asarray(videos[:e - n_hold]), jnp.asarray(lengths[:e - n_hold])
    net, opt = VIPNet(config), optax.adam(config.learning_rate)
    k_init, key = jax.random.split(key)
    params = _init(config, k_init)
    opt_state = opt.init(params)

    def step(carry, k, train_v, train_n):  # the videos are arguments: as closure constants XLA would fold them
        params, opt_state = carry
        k_seg, k_shift = jax.random.split(k)
        idx, ep = sample_segments(k_seg, train_n, config.batch_size, config.first_last)
        frames = _shift(k_shift, train_v[ep[None], idx], config.shift)  # [4, B, H, W, 3]

        def loss_fn(p):
            emb = net.apply(p, frames)
            return vip_loss(*emb, config.gamma, config.l1, config.l2)

        (loss, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
        updates, opt_state = opt.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), {"loss": loss, **parts}

    # One compiled step, driven from the host: inside a lax.scan (an XLA while loop) XLA:CPU runs these convolutions'
    # gradients ~15x slower than the same step compiled alone (one 128-frame gradient: 2.0 s alone, 29 s per scan
    # iteration, measured on the 2-core CPU); a 1-s step's dispatch costs nothing, and dispatch stays asynchronous.
    run = jax.jit(step, donate_argnums=0)
    curve, start, done, carry = [], time.perf_counter(), 0, (params, opt_state)
    while done < config.steps:
        n = min(log_every, config.steps - done)
        key, sub = jax.random.split(key)
        for k in jax.random.split(sub, n):
            carry, info = run(carry, k, train_v, train_n)
        done += n
        values = {k: float(v) for k, v in info.items()}  # waits for the chunk: the wall clock below includes it
        row = {"step": done, "wall_s": time.perf_counter() - start, **values}
        curve.append(row)
        if progress is not None:
            progress(done, row)
    params, opt_state = carry
    train_s = time.perf_counter() - start
    apply = net.apply
    embs = _embed_all(apply, params, videos, lengths)
    finals = np.stack([x[-1] for x in embs[:e - n_hold]])
    goal = finals.mean(0)
    d_start = float(np.median([np.linalg.norm(x[0] - goal) for x in embs[:e - n_hold]]))
    report = {"train_demos": e - n_hold, "heldout_demos": n_hold, "frames": int(lengths.sum()),
              "steps": config.steps, "train_wall_s": train_s, "device": str(jax.devices()[0].device_kind),
              "curve": curve, "heldout": _falls_along(embs[e - n_hold:]) if n_hold else None,
              "d_final_to_goal_median": float(np.median(np.linalg.norm(finals - goal, axis=-1))),
              "d_start": d_start}
    return VIPEncoder(config, params, goal.astype(np.float32), d_start, report)


def vip_score(encoder: VIPEncoder, emb: jax.Array) -> jax.Array:
    """clip(1 - d(emb, g) / d_start, 0, 1): 1 at the goal embedding, 0 at a typical demo start or farther."""
    d = jnp.linalg.norm(emb - jnp.asarray(encoder.goal), axis=-1)
    return jnp.clip(1.0 - d / encoder.d_start, 0.0, 1.0)


def vip_terminal_reward(encoder: VIPEncoder):
    """The learner's r_T (`irr_jax.rewards.terminal.TerminalReward`): `vip_score` of the episode's last window frame,
    0 after an abort or with a missing frame."""
    from irr_jax.rewards.terminal import TerminalReward, aborted

    def window(rec, valid, cause):
        last = jnp.maximum(jnp.sum(valid.astype(jnp.int32)) - 1, 0)
        ok = jnp.all(valid) & ~aborted(cause)
        return jnp.where(ok, vip_score(encoder, rec[last]), 0.0).astype(jnp.float32)

    return TerminalReward("vip", frame=lambda obs: encoder.embed(obs["image"]), window=window, needs_image=True)
