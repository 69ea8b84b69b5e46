"""Render one scripted episode of the cell to an MP4 and PNG frame grids (the whole episode, its window).

    irr-jax video --out runs/render --size 224 --layout 0 [--policy imperfect]

(`python scripts/render_rollout.py ...` is the same command.) Writes OUT/episode.mp4 (5 Hz), OUT/frames.png (16
frames spread over the episode) and OUT/window.png (the terminal window's frames, what IRR scores).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.envs import make
from irr_jax.envs.assets import load_eval_layouts
from irr_jax.envs.rollout import rollout_episodes
from irr_jax.envs.video import image_grid, write_mp4, write_png
from irr_jax.policies import POLICIES


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/render", help="output directory")
    ap.add_argument("--size", type=int, default=224, help="image side, px")
    ap.add_argument("--layout", type=int, default=0, help="index into the 50 evaluation layouts")
    ap.add_argument("--policy", default="expert", choices=sorted(POLICIES), help="scripted base policy")
    ap.add_argument("--task", default="cube_to_container")
    args = ap.parse_args(argv)
    if not 0 <= args.layout < 50 or args.size < 8:
        print(f"error: --layout must be in 0..49 (got {args.layout}) and --size >= 8 px (got {args.size})",
              file=sys.stderr)
        return 2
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
