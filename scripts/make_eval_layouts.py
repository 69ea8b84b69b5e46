"""Write the fixed evaluation layouts (50 per task) to assets/racer3/eval_layouts.json.

Run once; the file is then part of the protocol and must not be regenerated (a changed sampler would change
the evaluation set). Seed: irr_jax.envs.layouts.EVAL_SEED.
"""

from __future__ import annotations

import json

import jax
import numpy as np

from irr_jax.envs.assets import ASSET_DIR
from irr_jax.envs.config import EnvConfig
from irr_jax.envs.layouts import EVAL_SEED, N_EVAL_LAYOUTS, sample_layout


def main() -> None:
    table = {}
    for i, task in enumerate(("cube_to_container", "cube_to_target_container")):
        config = EnvConfig(task=task)
        keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(EVAL_SEED), i), N_EVAL_LAYOUTS)
        layouts = np.asarray(jax.vmap(lambda k, c=config: sample_layout(k, c))(keys))
        table[task] = {
            "columns": ["cube_x", "cube_y", "cube_yaw", "c0_x", "c0_y", "c0_yaw", "c1_x", "c1_y", "c1_yaw",
                        "target"],
            "units": "m, m, rad, m, m, rad, m, m, rad, index",
            "seed": EVAL_SEED,
            "layouts": [[round(float(v), 5) for v in row] for row in layouts],
        }
    path = ASSET_DIR / "eval_layouts.json"
    # One layout per line: the file is read by people as well as by load_eval_layouts.
    text = json.dumps(table, indent=1)
    for rows in (t["layouts"] for t in table.values()):
        for row in rows:
            text = text.replace(json.dumps(row, indent=1).replace("\n", "\n   "), json.dumps(row), 1)
    path.write_text(text + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
