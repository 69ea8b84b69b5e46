"""Render one scripted episode of the cell to an MP4 and PNG frame grids (the whole episode, its window).

    irr-jax video --out runs/render --size 224 --layout 0 [--policy imperfect]

    irr-jax video --out runs/render --policy imperfect --bank runs/banks/pi0_g4 --phi assets/policies/visual_pi0

Writes OUT/episode.mp4 (5 Hz), OUT/frames.png (16
frames spread over the episode) and OUT/window.png (the terminal window's frames, what IRR scores). With --bank
and --phi, every frame is embedded by phi (eq. 1, the bank's pooling) and scored against the task's bank (eq. 4,
the bank's tau), the score is drawn on the frames (a bar and its value; the window frames framed), the episode's
r_T (eq. 5 over the window, 0 for an aborted attempt) and the simulator's verdict are written on the last frame,
and OUT/reward.json holds the per-frame scores. The camera then renders at phi's resolution.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.cli.run_folder import clear_run_outputs
from irr_jax.cli_support import BAD_INPUT, emit_summary
from irr_jax.envs import TerminationCause, make, registered
from irr_jax.envs.assets import load_eval_layouts
from irr_jax.envs.config import CAMERAS, NUM_TASK_IDS, TASK_IDS
from irr_jax.envs.rollout import rollout_episodes
from irr_jax.envs.video import annotate_frames, image_grid, write_mp4, write_png
from irr_jax.policies import POLICIES

VIDEO_OUTPUTS = ("episode.mp4", "frames.png", "window.png", "reward.json", "command.json")  # what a video writes


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/render", help="output directory")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    ap.add_argument("--size", type=int, default=224, help="image side, px")
    ap.add_argument("--layout", type=int, default=0, help="index into the 50 evaluation layouts")
    ap.add_argument("--policy", default="expert", choices=sorted(POLICIES), help="scripted base policy")
    ap.add_argument("--task", default="cube_to_container", choices=list(registered()), help="the env rendered")
    ap.add_argument("--camera", default="third_person", choices=CAMERAS, help="the camera that films the episode")
    ap.add_argument("--bank", help="draw IRR's score against this reference bank (needs --phi)")
    ap.add_argument("--phi", help="the visual policy directory whose frozen encoder made the bank")
    ap.add_argument("--k", type=int, default=5, help="neighbours of eq. 3")
    ap.add_argument("--scale", type=int, default=0, help="enlargement of annotated frames (0: to >= 256 px)")
    args = parse_args(ap, argv, "video")
    if refused_output(args.out, args.overwrite, "dir", "a video"):
        return 2
    if not 0 <= args.layout < 50 or args.size < 8:
        print(f"error: --layout must be in 0..49 (got {args.layout}) and --size >= 8 px (got {args.size})",
              file=sys.stderr)
        return 2
    if bool(args.bank) != bool(args.phi):
        print("error: --bank and --phi go together (the bank's encoder is the policy's)", file=sys.stderr)
        return 2
    scorer = None
    if args.bank:
        try:
            scorer = _irr_scorer(args)
        except BAD_INPUT as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        args.size = scorer["size"]
    env = make(args.task, render=True, render_size=args.size, render_camera=args.camera)
    layouts = jnp.asarray(load_eval_layouts(args.task)[args.layout: args.layout + 1])
    r = rollout_episodes(env, POLICIES[args.policy], layouts, jax.random.PRNGKey(0), record=True)
    steps = int(r.steps[0])
    frames = np.asarray(r.trajectory["obs"]["image"][:steps, 0])
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    clear_run_outputs(out, VIDEO_OUTPUTS)  # --overwrite: an old reward.json or window.png never outlives its video
    write_mp4(out / "episode.mp4", frames)
    pick = np.linspace(0, steps - 1, min(16, steps)).astype(int)
    write_png(out / "frames.png", image_grid(frames[pick], cols=8))
    window = np.asarray(r.trajectory["window_frame"][:steps, 0]) > 0
    if window.any():
        write_png(out / "window.png", image_grid(frames[window], cols=int(window.sum())))
    cause = TerminationCause(int(r.cause[0])).name.lower()
    if scorer is not None:
        proprio = np.asarray(r.trajectory["obs"]["state"][:steps, 0, :20])  # obs "state": p_t [20], then the task
        s, r_t = scorer["score"](frames, window, int(r.cause[0]), proprio)
        scale = args.scale or max(1, -(-256 // args.size))
        annotated = annotate_frames(frames, s, window, scale, caption=f"{cause}, r_T={r_t:.2f}")
        write_mp4(out / "episode.mp4", annotated)
        write_png(out / "frames.png", image_grid(annotated[pick], cols=8))
        (out / "reward.json").write_text(json.dumps({
            "bank": args.bank, "phi": args.phi, "k": args.k, "cause": cause, "r_T": r_t,
            "window_frames": np.flatnonzero(window).tolist(), "frame_scores": [round(float(v), 5) for v in s]},
            indent=1) + "\n")
    files = ["episode.mp4", "frames.png"] + (["window.png"] if window.any() else []) + (
        ["reward.json"] if scorer is not None else [])
    emit_summary({"out": str(out), "steps": steps, "cause": cause, "files": files,
                  "r_T": None if scorer is None else r_t})
    return 0


def _irr_scorer(args) -> dict:
    """phi and the bank, checked against each other; score(frames, window, cause, proprio) -> (eq. 4 per frame, r_T)
    (proprio [T, 20]: p_t of every frame, which a bank's proprioceptive gate reads).

    r_T is the learner's own reward (`irr_bank_reward`: eq. 5 over the window frames, 0 for an aborted attempt),
    so the video shows what training would have been paid."""
    from irr_jax.experiments.reward_preparation import read_bank_report
    from irr_jax.policies.visual import VisualPolicy
    from irr_jax.rewards import ReferenceBank
    from irr_jax.rewards.demo_bank import bank_camera
    from irr_jax.rewards.terminal import irr_bank_reward

    if (camera := bank_camera(read_bank_report(args.bank), args.bank)) != args.camera:
        raise ValueError(f"the bank {args.bank} holds {camera}-camera endpoints and the video films the "
                         f"{args.camera} camera: pass --camera {camera}")
    phi = VisualPolicy.load(args.phi)
    bank = ReferenceBank.load(args.bank)
    reward = irr_bank_reward(phi, bank, k=args.k)  # checks phi's spec against the bank's and that tau is there
    spec = phi.embedding_spec(bank.spec.pooling)
    task = TASK_IDS[args.task]
    if task >= bank.num_tasks or bank.size(task) == 0:
        raise ValueError(f"{args.bank} has no references for task {args.task!r}")
    frame_records = jax.jit(jax.vmap(reward.frame))

    def score(frames, window, cause, proprio):
        z = jnp.concatenate([phi.embed(jnp.asarray(frames[i:i + 32]), bank.spec.pooling)
                             for i in range(0, len(frames), 32)])
        s = np.asarray(bank.score(z, task, args.k, spec))
        if not window.any():
            return s, 0.0
        m = int(window.sum())
        rec = frame_records({"image": jnp.asarray(frames[window]), "proprio": jnp.asarray(proprio[window]),
                             "task": jnp.broadcast_to(jax.nn.one_hot(task, NUM_TASK_IDS), (m, NUM_TASK_IDS))})
        return s, float(reward.window(rec, jnp.ones(m, bool), jnp.asarray(cause)))

    return {"size": phi.config.image_size, "score": score}

if __name__ == "__main__":
    sys.exit(main())
