"""How much of the residual's exploration noise a base policy survives, as JSON: success on sampled training layouts
when each executed command gets B * tanh(sigma * N(0, 1)) added on its translation and rotation (what the residual
SAC's initial policy does: zero mean, pre-tanh std sigma = exp(--init-log-std)).

    python scripts/base_perturbation.py --base visual --base-checkpoint assets/policies/visual_pi0_dagger \\
        --sigma 0,0.05,0.135 --translation 0.01 --rotation 0,0.02,0.1 --layouts 32 --out runs/base_noise.json

Each (sigma, B_translation, B_rotation) triple runs the same layouts (drawn from the training distribution with
--seed, never the validation or evaluation sets) through one compiled rollout; B = 0 on an axis leaves it alone.
Use it to choose `irr-jax train`'s --bound-rotation and --init-log-std for a base before spending a run on it.
`--blank-velocity` (a diagnostic, visual base only) feeds the base its training mean in place of p_t's joint
velocities, to test whether those inputs are what the noise breaks.
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.cli_support import run_json
from irr_jax.envs import make
from irr_jax.envs.layouts import sample_layout
from irr_jax.evaluation import evaluate
from irr_jax.policies.base_choice import BASE_KINDS, load_base


def _floats(text: str, flag: str) -> list[float]:
    vals = [float(v) for v in text.split(",") if v.strip()]
    if not vals or any(not (v >= 0 and np.isfinite(v)) for v in vals):
        raise ValueError(f"{flag} must be comma-separated finite values >= 0, got {text!r}")
    return vals


def perturbation_sweep(args) -> dict:
    if args.layouts < 1:
        raise ValueError(f"--layouts must be >= 1, got {args.layouts}")
    grid = list(itertools.product(_floats(args.sigma, "--sigma"), _floats(args.translation, "--translation"),
                                  _floats(args.rotation, "--rotation")))  # refused before the base loads
    base = load_base(args.base, args.base_checkpoint)
    env = make("cube_to_container", **base.env_overrides)
    policy = base.policy
    if args.blank_velocity:
        if base.kind != "visual":
            raise ValueError("--blank-velocity needs --base visual (the scripted base reads no velocity)")
        from irr_jax.policies.visual import JOINT_VELOCITY

        mean_qdot = jnp.asarray(base.policy.norm.state_mean)[JOINT_VELOCITY]

        def policy(obs, rng):  # the same pi_0, shown its demos' mean joint velocity
            return base.policy({**obs, "proprio": obs["proprio"].at[JOINT_VELOCITY].set(mean_qdot)}, rng)
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.layouts)
    layouts = np.asarray(jax.vmap(lambda k: sample_layout(k, env.config))(keys))

    def noisy(params, obs, a0, key):  # params = (sigma, B [6]): traced, so every triple reuses one compile
        sigma, scale = params
        return a0.at[:6].add(scale * jnp.tanh(sigma * jax.random.normal(key, (6,))))

    rows = []
    for sigma, bt, br in grid:
        if sigma == 0 and any(r["sigma"] == 0 for r in rows):
            continue  # no noise: B does not matter, one run of the base alone
        params = (jnp.float32(sigma), jnp.array([bt] * 3 + [br] * 3, jnp.float32))
        t0 = time.perf_counter()
        s = evaluate(policy, env=env, layouts=layouts, seed=args.seed, residual=noisy, residual_params=params)
        rows.append({"sigma": sigma, "B_translation_m": bt, "B_rotation_rad": br, "success_rate": s["success_rate"],
                     "successes": s["successes"], "episodes": s["episodes"], "wilson95": s["wilson95"],
                     "causes": {k: v for k, v in s["causes"].items() if v}, "wall_s": time.perf_counter() - t0})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    report = {"base": base.record, "blank_velocity": args.blank_velocity,
              "layouts": f"{args.layouts} sampled training layouts (seed {args.seed})",
              "noise": "a0[:6] += B * tanh(sigma * N(0, 1)) at every executed step", "rows": rows}
    if args.out:
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.out).write_text(json.dumps(report, indent=1) + "\n")
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="visual", choices=BASE_KINDS)
    ap.add_argument("--base-checkpoint", help="--base visual: its policy directory (default: the shipped pi_0)")
    ap.add_argument("--sigma", default="0,0.05,0.135", help="pre-tanh noise std(s), comma-separated")
    ap.add_argument("--translation", default="0.01", help="B on x, y, z, m per step, comma-separated")
    ap.add_argument("--rotation", default="0,0.02,0.1", help="B on the rotation vector, rad per step, comma-separated")
    ap.add_argument("--layouts", type=int, default=32, help="sampled training layouts")
    ap.add_argument("--seed", type=int, default=7, help="the layouts' and the noise's seed")
    ap.add_argument("--blank-velocity", action="store_true",
                    help="show the base its training-mean joint velocity (a diagnostic)")
    ap.add_argument("--out", help="also write the JSON here")
    return run_json(lambda: perturbation_sweep(ap.parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
