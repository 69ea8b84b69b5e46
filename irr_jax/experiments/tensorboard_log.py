"""Training metrics as TensorBoard event files beside the JSON lines: `tensorboard --logdir runs/` shows a run live.

    log = TensorBoardLog(out / "tb")          # one event file per run (per resume)
    log(row)                                  # every numeric field of a progress row, at step = env steps
    log.close()

A progress row is what `train_with_selection` logs (`irr_jax.experiments.residual_run`): the epoch's training
metrics (losses, alpha, rewards, episodes, successes, eq. 6's accepted counts), the wall clock, and on evaluation
epochs the validation success and its Wilson interval. Derived per-epoch rates are added where their counts are
there: `train/success_rate` (verified successes / episodes), `train/mean_r_T` (the mean terminal reward, the IRR
score under an IRR reward) and `train/env_steps_per_s`. Validation figures go under `validation/`.
"""

from __future__ import annotations

import math
import pathlib


class TensorBoardLog:
    def __init__(self, log_dir):
        from tensorboardX import SummaryWriter

        self.dir = pathlib.Path(log_dir)
        self.writer = SummaryWriter(str(self.dir))
        self._last = None  # (env steps, wall s) of the previous row

    def scalars(self, row: dict) -> dict[str, float]:
        """The tag -> value pairs written for one progress row."""
        out = {}
        for key, v in row.items():
            if key in ("env_steps", "wilson95", "causes", "layouts", "best") or isinstance(v, bool | str | dict):
                continue
            if isinstance(v, int | float) and math.isfinite(v):
                out[("validation/" if key == "success" else "train/") + key] = float(v)
        if "wilson95" in row:
            out["validation/wilson95_low"], out["validation/wilson95_high"] = map(float, row["wilson95"])
        if row.get("episodes"):
            out["train/success_rate"] = row["successes"] / row["episodes"]
            out["train/mean_r_T"] = row["terminal_reward_sum"] / row["episodes"]
        if self._last is not None and row["wall_s"] > self._last[1]:
            out["train/env_steps_per_s"] = (row["env_steps"] - self._last[0]) / (row["wall_s"] - self._last[1])
        return out

    def __call__(self, row: dict) -> None:
        for tag, v in self.scalars(row).items():
            self.writer.add_scalar(tag, v, int(row["env_steps"]))
        self.writer.flush()
        self._last = (row["env_steps"], row["wall_s"])

    def close(self) -> None:
        self.writer.close()
