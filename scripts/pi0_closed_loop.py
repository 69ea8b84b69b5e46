"""Where a visual pi_0's closed loop goes wrong: perception on its own states, and where it first closes the gripper.

    python scripts/pi0_closed_loop.py --policy runs/pi0_wrist/policy --layouts 8 --out runs/pi0_wrist/closed_loop.json

Rolls the policy out on the first N *validation* layouts (mujoco backend, its recorded trajectory) and reports, per
episode and pooled: the termination cause; the TCP's horizontal distance to the cube where the gripper is first
commanded closed; whether the cube was lifted (and, while it is carried, perception's release point against the
container and how far from it the carry ends); and perception's grasp-offset error on the policy's own pre-grasp
states (its predicted grasp point against the cube's position, a privileged diagnostic: the policy never reads it),
binned by how far the TCP is from the cube. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.envs import make
from irr_jax.envs.assets import load_layouts
from irr_jax.envs.rollout import rollout_episodes
from irr_jax.envs.termination import TerminationCause
from irr_jax.policies.visual import TCP_POS, VisualPolicy

BINS_M = (0.0, 0.03, 0.08, 1.0)  # horizontal TCP-cube distance bins for perception's error


def closed_loop_report(policy: VisualPolicy, layouts: np.ndarray, task: str = "cube_to_container") -> dict:
    env = make(task, backend="mujoco", **policy.env_overrides)
    res = rollout_episodes(env, policy, jnp.asarray(layouts), jax.random.PRNGKey(0), record=True)
    traj = jax.tree.map(np.asarray, res.trajectory)
    done = traj["done"] > 0  # [T, N], after each step
    live = np.concatenate([np.ones((1, done.shape[1]), bool), ~done[:-1]], 0)
    proprio, cube = traj["obs"]["state"][..., :20], traj["privileged"][..., :3]  # obs["state"]: p_t and task
    tcp = proprio[..., TCP_POS]
    closing = (traj["action"][..., 6] > 0) & live

    def predicted_points(rows, i: int) -> np.ndarray:
        """Perception's goal offsets [R, 2, 3] (m: grasp, release) on trajectory rows `rows` of episode i."""
        wrist = traj["obs"]["wrist_image"][rows, i] if policy.config.wrist else None
        return np.asarray(policy.goal_offsets(traj["obs"]["image"][rows, i], proprio[rows, i],
                                              traj["obs"]["state"][rows, i, 20:], wrist)[0])

    rows, errs, gains, dists = [], [], [], []
    for i in range(layouts.shape[0]):
        steps = int(live[:, i].sum())
        first = int(np.argmax(closing[:, i])) if closing[:steps, i].any() else steps
        gap = np.linalg.norm(tcp[:first, i, :2] - cube[:first, i, :2], axis=-1)
        # perception on the pre-grasp states the policy itself visited (batched over the episode's frames)
        err, gain, believed = np.full(first, np.nan), np.full(first, np.nan), None
        if first and policy.config.goal_offsets:
            # trajectory row t is the state after step t: rows < first are the states before the first close
            pred = predicted_points(slice(0, first), i)[:, 0]
            truth = cube[:first, i] - tcp[:first, i]
            err = np.linalg.norm(pred[:, :2] - truth[:, :2], axis=-1)
            # the predicted offset's component along the true one, over the true one's length (1: unbiased,
            # < 1: perception thinks the cube is nearer than it is)
            gain = np.sum(pred[:, :2] * truth[:, :2], -1) / np.maximum(np.sum(truth[:, :2] ** 2, -1), 1e-8)
            believed = float(np.linalg.norm(pred[-1, :2])) if first < steps else None  # where it closed from
        errs.append(err)
        gains.append(gain)
        dists.append(gap)
        lift = float(cube[:steps, i, 2].max() - cube[0, i, 2])
        carried = np.flatnonzero(cube[:steps, i, 2] > cube[0, i, 2] + 0.02)  # the cube in the air
        release_err, container_gap = None, None
        if len(carried) and policy.config.goal_offsets:  # where it thinks the release is, against the container
            pred = predicted_points(carried, i)[:, 1]
            box = traj["privileged"][carried, i, 10:12]
            release_err = float(np.median(np.linalg.norm(pred[:, :2] + tcp[carried, i, :2] - box, axis=-1)))
            container_gap = float(np.linalg.norm(tcp[carried[-1], i, :2] - box[-1]))
        rows.append({"layout": i, "cause": TerminationCause(int(res.cause[i])).name.lower(), "steps": steps,
                     "first_close_step": first if first < steps else None,
                     "first_close_gap_m": float(np.linalg.norm(tcp[first, i, :2] - cube[first, i, :2]))
                     if first < steps else None,
                     "predicted_gap_at_close_m": believed,
                     "closest_gap_before_close_m": float(gap.min()) if first else None,
                     "lifted": lift > 0.02, "median_offset_error_m": float(np.nanmedian(err)) if first else None,
                     "carried_steps": int(len(carried)), "median_release_point_error_m": release_err,
                     "container_gap_when_last_carried_m": container_gap,
                     "final_tcp_m": [round(float(v), 3) for v in tcp[steps - 1, i]]})
    err, gain, gap = np.concatenate(errs), np.concatenate(gains), np.concatenate(dists)
    bins = {}
    for lo, hi in zip(BINS_M[:-1], BINS_M[1:], strict=True):
        m = (gap >= lo) & (gap < hi) & np.isfinite(err)
        bins[f"{lo * 100:.0f}-{hi * 100:.0f} cm"] = {"frames": int(m.sum()),
                                                     "median_error_m": float(np.median(err[m])) if m.any() else None,
                                                     "median_gain": float(np.median(gain[m])) if m.any() else None}
    gaps = [r["first_close_gap_m"] for r in rows if r["first_close_gap_m"] is not None]
    return {"episodes": rows, "pooled": {
        "successes": sum(r["cause"] == "success" for r in rows), "lifted": sum(r["lifted"] for r in rows),
        "median_first_close_gap_m": float(np.median(gaps)) if gaps else None,
        "median_offset_error_m": float(np.nanmedian(err)) if np.isfinite(err).any() else None,
        "offset_error_by_gap": bins}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", required=True, help="a visual policy directory (a run's OUT/policy or assets/...)")
    ap.add_argument("--layouts", type=int, default=8, help="the first N validation layouts")
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args(argv)
    if args.layouts < 1:
        raise SystemExit(f"--layouts must be >= 1, got {args.layouts}")
    policy = VisualPolicy.load(args.policy)
    report = {"policy": args.policy, "split": "validation",
              **closed_loop_report(policy, load_layouts("cube_to_container", "validation")[: args.layouts])}
    text = json.dumps(report, indent=2)
    if args.out:
        pathlib.Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
