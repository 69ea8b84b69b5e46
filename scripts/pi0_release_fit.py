"""Whether a visual pi_0 learned the release: its gripper command on the DAgger rows labelled "open" while holding.

    python scripts/pi0_release_fit.py --policy runs/d3g/policy --rows runs/dagger/d3.npz --n 64

Picks N rows of a relabelled-rollouts file (`irr_jax.data.relabel`) where the fingers hold the cube and the
labeller's first action opens the gripper, and reports the policy's first and second gripper commands on them (> 0
keeps it closed), with its own perceived goal offsets and with the labels' offsets given instead (what control
alone does), and perception's release-point error on those rows. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import sys

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.data.relabel import load_relabelled
from irr_jax.policies.scripted import holding_cube
from irr_jax.policies.training_rows import GRIPPER
from irr_jax.policies.visual import GOAL_OFFSET_SCALE, VisualPolicy


def release_fit(policy: VisualPolicy, rows: dict, n: int, seed: int = 0) -> dict:
    holding = np.asarray(holding_cube(jnp.asarray(rows["state"][:, 19])))
    opens = np.flatnonzero(holding & (rows["target"][:, 0, GRIPPER] <= 0))
    if len(opens) == 0:
        raise ValueError("no row holds the cube with an 'open' label (a rollout file with releases is needed)")
    pick = np.sort(np.random.default_rng(seed).choice(opens, min(n, len(opens)), replace=False))
    wrist = rows["wrist_frames"][pick] if policy.config.wrist else None
    fn = jax.jit(lambda p, im, s, t, g, w: policy.apply_with_offsets(p, im, s, t, g, w))
    report = {"rows": int(len(rows["state"])), "holding": int(holding.sum()), "holding_open_label": int(len(opens)),
              "picked": int(len(pick))}
    for name, given in (("perceived_offsets", None), ("label_offsets", jnp.asarray(rows["offsets"][pick]))):
        chunk, off = fn(policy.params, rows["frames"][pick], rows["state"][pick], rows["task"][pick], given, wrist)
        grip = np.asarray(chunk)[..., GRIPPER] * policy.norm.action_std[GRIPPER] + policy.norm.action_mean[GRIPPER]
        report[name] = {"first_grip_median": float(np.median(grip[:, 0])),
                        "second_grip_median": float(np.median(grip[:, 1])),
                        "first_opens_fraction": float((grip[:, 0] <= 0).mean())}
        if given is None:
            err = (np.asarray(off) - rows["offsets"][pick])[:, 3:6] * GOAL_OFFSET_SCALE
            report["release_point_error_m"] = np.median(np.abs(err), 0).round(4).tolist()
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", required=True)
    ap.add_argument("--rows", required=True, help="a relabelled-rollouts .npz")
    ap.add_argument("--n", type=int, default=64)
    args = ap.parse_args(argv)
    policy = VisualPolicy.load(args.policy)
    rows = load_relabelled(args.rows, wrist=policy.config.wrist, task_dim=policy.config.task_dim)
    print(json.dumps({"policy": args.policy, "rows_file": args.rows, **release_fit(policy, rows, args.n)}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
