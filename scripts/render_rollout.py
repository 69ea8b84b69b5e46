"""Render one scripted episode of the cell to an MP4 and a PNG frame grid.

    python scripts/render_rollout.py --out runs/render --size 224 --layout 0 [--policy imperfect]
"""

from __future__ import annotations

import argparse
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.envs import make
from irr_jax.envs.assets import load_eval_layouts
from irr_jax.envs.rollout import rollout_episodes
from irr_jax.envs.video import image_grid, write_mp4, write_png
from irr_jax.policies import POLICIES


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/render")
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--layout", type=int, default=0, help="index into the 50 evaluation layouts")
    ap.add_argument("--policy", default="expert", choices=sorted(POLICIES))
    ap.add_argument("--task", default="cube_to_container")
    args = ap.parse_args()
    env = make(args.task, render=True, render_size=args.size)
    layouts = jnp.asarray(load_eval_layouts(args.task)[args.layout: args.layout + 1])
    r = rollout_episodes(env, POLICIES[args.policy], layouts, jax.random.PRNGKey(0), record=True)
    steps = int(r.steps[0])
    frames = np.asarray(r.trajectory["obs"]["image"][:steps, 0])
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_mp4(out / "episode.mp4", frames)
    pick = np.linspace(0, steps - 1, min(16, steps)).astype(int)
    write_png(out / "frames.png", image_grid(frames[pick], cols=8))
    window = np.asarray(r.trajectory["window_frame"][:steps, 0]) > 0
    if window.any():
        write_png(out / "window.png", image_grid(frames[window], cols=int(window.sum())))
    print(f"{steps} steps, cause {int(r.cause[0])}; wrote {out}/episode.mp4, frames.png, window.png")


if __name__ == "__main__":
    main()
