"""The RQ1 control: a visual policy of the same architecture as a trained one, its weights freshly initialized.

    python scripts/random_phi_control.py --policy assets/policies/visual_pi0 --seed 0 --out runs/phi_random
    irr-jax bank --data assets/demos/pi0_windows --policy runs/phi_random --pooling grid4x4 \\
        --eta-leave-out episode --out runs/banks/random_g4_po
    irr-jax nearmiss --from data/nearmiss100_po --out runs/nm_random --policy runs/phi_random \\
        --bank random=runs/banks/random_g4_po

Same config and normalization, weights from `VisualPolicy.init_params(config, PRNGKey(seed))`: whatever the
trained phi separates beyond this one is what imitation taught its encoder (the seed's claim that the policy's own
encoder is the right feature space). The policy acts at random; only its encoder is meant to be used.
"""

from __future__ import annotations

import argparse
import sys

import jax

from irr_jax.cli_support import run_json
from irr_jax.policies.visual import VisualPolicy


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", required=True, help="the trained visual policy whose architecture is copied")
    ap.add_argument("--seed", type=int, default=0, help="initialization seed")
    ap.add_argument("--out", required=True, help="directory of the random-init policy")
    args = ap.parse_args(argv)

    def run() -> dict:
        trained = VisualPolicy.load(args.policy)
        params = VisualPolicy.init_params(trained.config, jax.random.PRNGKey(args.seed))
        policy = VisualPolicy(trained.config, params, trained.norm)
        policy.save(args.out, {"made_by": "scripts/random_phi_control.py", "architecture_of": args.policy,
                               "init_seed": args.seed})
        return {"out": args.out, "spec": policy.embedding_spec().__dict__, "architecture_of": args.policy}

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
