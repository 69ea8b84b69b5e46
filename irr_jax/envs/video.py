"""Writing frames: PNG image grids and MP4 videos through OpenCV (host side, uint8 RGB in)."""

from __future__ import annotations

import pathlib

import numpy as np


def image_grid(frames: np.ndarray, cols: int = 8, pad: int = 2) -> np.ndarray:
    """[N, H, W, 3] uint8 -> one [rows*(H+pad)-pad, cols*(W+pad)-pad, 3] image, white padding."""
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 [N, H, W, 3], got {frames.dtype} {frames.shape}")
    n, h, w, _ = frames.shape
    cols = max(1, min(cols, n))
    rows = -(-n // cols)
    grid = np.full((rows * (h + pad) - pad, cols * (w + pad) - pad, 3), 255, np.uint8)
    for i, f in enumerate(frames):
        r, c = divmod(i, cols)
        grid[r * (h + pad): r * (h + pad) + h, c * (w + pad): c * (w + pad) + w] = f
    return grid


def write_png(path: str | pathlib.Path, image: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), cv2.cvtColor(np.asarray(image), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")


def write_mp4(path: str | pathlib.Path, frames: np.ndarray, fps: float = 5.0) -> None:
    """Frames [T, H, W, 3] uint8 RGB -> MP4 (mp4v); 5 fps = the 5 Hz control rate in real time."""
    import cv2

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[0] == 0:
        raise ValueError(f"frames must be [T, H, W, 3] with T > 0, got {frames.shape}")
    h, w = frames.shape[1:3]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not out.isOpened():
        raise OSError(f"could not open a video writer for {path}")
    try:
        for f in frames:
            out.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    finally:
        out.release()


BAR_PX = 14  # height of the score bar under each annotated frame


def annotate_frames(frames: np.ndarray, scores: np.ndarray, window: np.ndarray, scale: int = 4,
                    caption: str = "") -> np.ndarray:
    """Frames [T, H, W, 3] uint8 with a per-frame score in [0, 1] drawn on them -> [T, s*H + BAR_PX, s*W, 3].

    Each frame is enlarged s times (nearest neighbour) and gets a bar beneath it whose filled length is the score
    (green over 0.5, orange below), the score as text, and, on the window frames (`window`, bool [T]), a yellow
    border and the word "window". `caption` (e.g. the outcome and r_T) is written on the last frame."""
    import cv2

    frames, scores, window = np.asarray(frames), np.asarray(scores, np.float64), np.asarray(window, bool)
    if frames.ndim != 4 or frames.dtype != np.uint8 or scores.shape != frames.shape[:1] or window.shape != scores.shape:
        raise ValueError(f"frames must be uint8 [T, H, W, 3] with scores and window [T]; got {frames.dtype} "
                         f"{frames.shape}, {scores.shape}, {window.shape}")
    if scale < 1:
        raise ValueError(f"scale must be >= 1, got {scale}")
    t, h, w, _ = frames.shape
    big = frames.repeat(scale, axis=1).repeat(scale, axis=2)
    out = np.zeros((t, h * scale + BAR_PX, w * scale, 3), np.uint8)
    out[:, : h * scale] = big
    font = cv2.FONT_HERSHEY_SIMPLEX
    for i in range(t):
        f = out[i]
        s = float(np.clip(scores[i], 0.0, 1.0)) if np.isfinite(scores[i]) else 0.0
        fill = int(round(s * (w * scale)))
        f[h * scale + 2: h * scale + BAR_PX - 2, :fill] = (60, 200, 60) if s >= 0.5 else (230, 140, 40)
        cv2.putText(f, f"IRR s={scores[i]:.2f}", (4, 14), font, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        if window[i]:
            cv2.rectangle(f, (0, 0), (w * scale - 1, h * scale - 1), (255, 220, 0), 2)
            cv2.putText(f, "window", (4, 30), font, 0.45, (255, 220, 0), 1, cv2.LINE_AA)
        if caption and i == t - 1:
            cv2.putText(f, caption, (4, h * scale - 6), font, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return out
