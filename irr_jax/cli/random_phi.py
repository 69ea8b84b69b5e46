"""`irr-jax random-phi`: the command line of `irr_jax.policies.shipping.random_init_copy`: RQ1's control encoder, a
trained visual policy's architecture with fresh weights, saved as a policy a bank and the near-miss benchmark read.

    irr-jax random-phi --policy assets/policies/visual_pi0 --seed 0 --out runs/phi_random
    irr-jax bank --data assets/demos/pi0_windows --policy runs/phi_random --pooling grid4x4 \\
        --eta-leave-out episode --out runs/banks/random_g4_po
"""

from __future__ import annotations

import argparse
import sys

DESCRIPTION = ("RQ1's control encoder: a trained visual policy's architecture and normalization with freshly "
               "initialized weights (whatever the trained phi separates beyond it, imitation taught).")


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import run_json

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--policy", required=True, help="the trained visual policy whose architecture is copied")
    ap.add_argument("--seed", type=int, default=0, help="initialization seed")
    ap.add_argument("--out", required=True, help="directory of the random-init policy")
    ap.add_argument("--overwrite", action="store_true", help="replace a policy already at OUT")
    args = parse_args(ap, argv, "random-phi")

    def run() -> dict:
        import pathlib

        import jax

        from irr_jax.cli.run_folder import guard_files
        from irr_jax.policies.shipping import random_init_copy
        from irr_jax.policies.visual import VisualPolicy

        out = pathlib.Path(args.out)
        guard_files([out / "policy.safetensors", out / "policy.json"], args.overwrite, "a policy")
        policy = random_init_copy(VisualPolicy.load(args.policy), jax.random.PRNGKey(args.seed))
        policy.save(out, {"made_by": "irr-jax random-phi", "architecture_of": args.policy, "init_seed": args.seed})
        return {"out": str(out), "spec": policy.embedding_spec().__dict__, "architecture_of": args.policy}

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
