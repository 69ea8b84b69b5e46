"""`irr-jax train-vip`: train the VIP encoder (the external reward of RQ2's condition 4) on a demo dataset's videos.

    irr-jax train-vip --data data/demos --out runs/vip                 # 3,000 steps at 64 px (2-core CPU: minutes)
    irr-jax train --reward vip --vip runs/vip --out runs/vip_residual  # the residual learner on VIP's r_T

Only successful demonstrations are used (their last frame is the goal); every `--stride`-th frame is kept, and the
last one always. The run directory gets vip.safetensors + vip.json (config, goal embedding, d_start, the report:
loss curve, wall clock, held-out check) and the summary goes to standard output (JSON when piped).
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

from irr_jax.external.vip import VIPConfig


def load_demo_videos(data, stride: int, image_size: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """Successful demos' frames, every `stride`-th plus the last, resized to image_size: (videos uint8 [E, T, S, S,
    3] zero-padded, lengths [E], counts and the frames' own size, which the learner's camera renders at)."""
    from irr_jax.data.dataset import DemoDataset

    ds = DemoDataset(data)
    if ds.camera is None:
        raise ValueError(f"{data}: the dataset has no camera stream (VIP trains on images)")
    clips, size = [], None
    for i in range(ds.num_episodes):
        if not ds.episodes[i].get("success", False):
            continue
        frames = ds.frames(i)
        size = frames.shape[1]
        keep = sorted(set(range(0, len(frames), stride)) | {len(frames) - 1})
        clips.append(frames[keep])
    if clips and size != image_size:  # one compiled resize over fixed-size chunks of all the kept frames
        resize = jax.jit(lambda x: jax.image.resize(x.astype(np.float32), (x.shape[0], image_size, image_size, 3),
                                                    "linear"))
        flat, chunk = np.concatenate(clips), 256
        pad = -len(flat) % chunk
        flat = np.concatenate([flat, np.zeros((pad,) + flat.shape[1:], np.uint8)])
        out = np.concatenate([np.clip(np.round(np.asarray(resize(flat[i:i + chunk]))), 0, 255).astype(np.uint8)
                              for i in range(0, len(flat), chunk)])[:len(flat) - pad]
        clips = np.split(out, np.cumsum([len(c) for c in clips])[:-1])
    if len(clips) < 2:
        raise ValueError(f"{data}: {len(clips)} successful demos; VIP needs at least 2")
    lengths = np.array([len(c) for c in clips], np.int32)
    videos = np.zeros((len(clips), lengths.max(), image_size, image_size, 3), np.uint8)
    for i, c in enumerate(clips):
        videos[i, :len(c)] = c
    return videos, lengths, {"demos": ds.num_episodes, "successful": len(clips), "source_frame_size": int(size)}


def _parser() -> argparse.ArgumentParser:
    d = VIPConfig()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="a LeRobot v3.0 demo dataset (irr-jax demos) with a camera")
    ap.add_argument("--out", required=True, help="directory for vip.safetensors and vip.json")
    ap.add_argument("--steps", type=int, default=d.steps, help="gradient steps")
    ap.add_argument("--batch", type=int, default=d.batch_size, help="segments per step (4 frames each)")
    ap.add_argument("--image-size", type=int, default=d.image_size, help="px, square input of the encoder")
    ap.add_argument("--dim", type=int, default=d.dim, help="embedding size")
    ap.add_argument("--stride", type=int, default=3, help="keep every STRIDE-th demo frame (5 fps demos: ~50 per "
                    "demo at 3)")
    ap.add_argument("--lr", type=float, default=d.learning_rate, help="Adam learning rate")
    ap.add_argument("--gamma", type=float, default=d.gamma, help="VIP's discount per kept frame")
    ap.add_argument("--seed", type=int, default=0, help="initialisation and batches")
    ap.add_argument("--progress", action="store_true", help="a progress bar on stderr")
    ap.add_argument("--overwrite", action="store_true", help="replace an encoder already in OUT")
    return ap
