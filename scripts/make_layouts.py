"""Write a fixed layout set into assets/racer3/: one of irr_jax.envs.layouts.SPLITS (50, 50, 200 or 100 per task).

    python scripts/make_layouts.py --split validation     # assets/racer3/validation_layouts.json

Each task's set is written once and is then part of the protocol: the script never rewrites a task already in the
file (a changed sampler would silently change the set); run on an existing file it adds the tasks the file lacks
(cube_to_fixture's were added that way) and refuses when there are none. Seeds and sizes: irr_jax.envs.layouts.SPLITS
(evaluation 20260331, validation 20261215, evaluation200 20261223, validation100 20261224); tune and select on
validation(100), report once on evaluation(200).
"""

from __future__ import annotations

import argparse
import json
import sys

import jax
import numpy as np

from irr_jax.envs.assets import ASSET_DIR
from irr_jax.envs.config import EnvConfig
from irr_jax.envs.layouts import SPLITS, sample_layout

TASKS = ("cube_to_container", "cube_to_target_container", "cube_to_fixture")  # append only: the index seeds a task


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", required=True, choices=sorted(SPLITS))
    args = ap.parse_args(argv)
    name, seed, count = SPLITS[args.split]
    path = ASSET_DIR / name
    table = json.loads(path.read_text()) if path.exists() else {}
    missing = [task for task in TASKS if task not in table]
    if not missing:
        print(f"{path} has every task's layouts: a fixed layout set is never regenerated (delete it by hand if you "
              "mean to)", file=sys.stderr)
        return 2
    for task in missing:
        i = TASKS.index(task)  # the task's place in TASKS, never reordered, seeds its draws
        config = EnvConfig(task=task)
        keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), i), count)
        layouts = np.asarray(jax.vmap(lambda k, c=config: sample_layout(k, c))(keys))
        table[task] = {
            "split": args.split,
            "columns": ["cube_x", "cube_y", "cube_yaw", "c0_x", "c0_y", "c0_yaw", "c1_x", "c1_y", "c1_yaw",
                        "target"],
            "units": "m, m, rad, m, m, rad, m, m, rad, index",
            "seed": seed,
            "layouts": [[round(float(v), 5) for v in row] for row in layouts],
        }
    # One layout per line: the file is read by people as well as by load_layouts.
    text = json.dumps(table, indent=1)
    for rows in (t["layouts"] for t in table.values()):
        for row in rows:
            text = text.replace(json.dumps(row, indent=1).replace("\n", "\n   "), json.dumps(row), 1)
    path.write_text(text + "\n")
    print(f"wrote {path} (added {', '.join(missing)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
