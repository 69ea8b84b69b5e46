"""A residual training run with honest selection: validate on one layout set, report once on another.

    rows, ts = train_with_selection(sac, epoch, ts, validate, ckpt, RunSchedule(eval_every=10), log_path)
    summary = final_report(sac, ts, ckpt, report)

- `validate(params)` scores a combined controller on the *validation* layouts (params None: the base policy
  alone) and returns a summary with "success_rate", "wilson95" and "causes" (`irr_jax.evaluation.evaluate`).
- The zero residual is the first candidate of best-so-far selection: a fresh run saves its initial state (the
  actor's output layer starts at zero, so the combined controller is the base) with the base's validation
  success, and a later checkpoint becomes best only by beating it. So `best/` is never a controller that scored
  below the base on validation, and a run stopped early hands out the base rather than a worse policy.
- `report(params)` scores a controller on the *evaluation* layouts (pooled over base seeds; params None: the
  base); `final_report` calls it once each for the final policy, the selected one (unless it is the final one)
  and the base.
Python only loops over epochs; each epoch is one compiled call.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import sys
import time
from collections.abc import Callable

import jax

from irr_jax.agents.checkpoint import Checkpoints
from irr_jax.stats import paired_exact_test


@dataclasses.dataclass(frozen=True)
class RunSchedule:
    epochs: int = 1000  # upper bound on compiled epochs
    eval_every: int = 10  # epochs between validation evaluations (and checkpoints)
    time_budget_s: float = 0.0  # > 0: stop after the epoch that crosses it

    def __post_init__(self):
        if self.epochs < 1 or self.eval_every < 1:
            raise ValueError(f"epochs ({self.epochs}) and eval_every ({self.eval_every}) must be >= 1")
        if self.time_budget_s < 0:
            raise ValueError(f"time_budget_s must be >= 0 s, got {self.time_budget_s}")


def _validation_row(ev: dict) -> dict:
    return {"success": ev["success_rate"], "wilson95": ev["wilson95"], "causes": ev["causes"],
            "layouts": "validation"}


def train_with_selection(sac, epoch: Callable, ts, validate: Callable, ckpt: Checkpoints, schedule: RunSchedule,
                         log_path, config=None, meta: dict | None = None, resume: bool = False,
                         echo: Callable[[dict], None] | None = None) -> tuple[list[dict], object]:
    """Run epochs, validate and checkpoint every `eval_every` (and at the end); returns (rows, final state).

    Row 0 of the log (`log_path`, JSON lines) is the base alone on validation; with `resume`, the run continues as
    if it had not stopped: from the newest checkpoint that restores (a truncated newest one falls back to the one
    before), with the log cut back to that checkpoint's step (rows a killed process logged after it go), to the same
    total of `schedule.epochs` epochs on the same evaluation schedule, the wall clock counted from the restored
    row's (a jitted `epoch` is compiled before it restarts: the budget pays for one compilation per run). Ctrl-C
    (KeyboardInterrupt) mid-run saves the state of the last logged epoch and raises `TrainingInterrupted`; a partly
    run epoch is dropped."""
    log_path = pathlib.Path(log_path)
    start = time.perf_counter()
    if resume:
        if ckpt.latest_step() is None or not log_path.exists():
            raise FileNotFoundError(f"nothing to resume: no checkpoint in {ckpt.dir} or no log {log_path}")
        ts, step, skipped = ckpt.restore_intact(like=ts)
        for why in skipped:
            print(f"skipped a checkpoint that does not restore: {why}", file=sys.stderr)
        ckpt.drop_after(step)  # the epochs after it run again: their old checkpoints go
        rows = [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()]
        rows = [r for r in rows if r["env_steps"] <= step]
        if not rows or rows[-1]["env_steps"] != step:
            raise FileNotFoundError(f"cannot resume: the log {log_path} has no row at the restored step {step}")
        if hasattr(epoch, "lower"):  # a jitted epoch: compile it before the clock restarts, so the time budget is
            epoch = epoch.lower(ts).compile()  # not charged a second compilation (the first run's paid for one)
        start = time.perf_counter() - rows[-1]["wall_s"]
    else:
        rows = [{"env_steps": 0, "wall_s": 0.0, **_validation_row(validate(None))}]
        rows[0]["best"] = ckpt.save(0, ts, config, meta=meta, metrics={"success": rows[0]["success"]})
    done = len(rows) - 1  # epochs run so far (row 0 is the base alone, then one row per epoch)
    if 0 < schedule.time_budget_s < rows[-1]["wall_s"]:
        done = schedule.epochs  # the budget was spent before the stop: nothing is left to run
    with open(log_path, "w") as log:
        log.writelines(json.dumps(r) + "\n" for r in rows)  # a resumed log: cut back to the restored step
        log.flush()
        if not resume and echo is not None:  # the base alone: the curve's first point
            echo(rows[0])
        for e in range(done, schedule.epochs):
            try:
                new, info = epoch(ts)
                row = {"env_steps": int(new.env_steps), "wall_s": time.perf_counter() - start,
                       **jax.tree.map(float, info)}
                last = e + 1 == schedule.epochs or 0 < schedule.time_budget_s < row["wall_s"]
                if (e + 1) % schedule.eval_every == 0 or last:
                    row.update(_validation_row(validate(sac.policy_params(new))))
                    row["best"] = ckpt.save(int(new.env_steps), new, config, meta=meta,
                                            metrics={"success": row["success"]})
            except KeyboardInterrupt:  # Ctrl-C: keep the last epoch that the log holds, then stop
                step = int(ts.env_steps)
                if ckpt.latest_step() != step:
                    ckpt.save(step, ts, config, meta=meta)  # no metrics: never a best-so-far candidate
                raise TrainingInterrupted(step, ckpt.dir) from None
            ts = new
            rows.append(row)
            log.write(json.dumps(row) + "\n")
            log.flush()
            if echo is not None:
                echo(row)
            if last:
                break
    return rows, ts


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during `train_with_selection`: the state after the last logged epoch is checkpointed (`step`, env
    steps) in `directory`; `resume=True` continues from it with the log intact."""

    def __init__(self, step: int, directory):
        super().__init__(f"interrupted: checkpoint at env step {step} in {directory}; continue with --resume")
        self.step, self.directory = step, directory


def final_report(sac, ts, ckpt: Checkpoints, report: Callable | None) -> dict:
    """Selection outcome and the one use of the evaluation layouts: the final policy, the selected (best/) one
    and the base alone, each through `report` (skipped when report is None)."""
    best_step = ckpt.latest_step(best=True)
    if best_step is None:
        raise FileNotFoundError(f"no best checkpoint in {ckpt.dir}: train_with_selection saves one first")
    out = {"selection_layouts": "validation", "best_step": best_step,
           "best_validation_success": ckpt.best_value(), "residual_beats_base": best_step > 0}
    if best_step == 0:
        out["note"] = ("no residual has beaten the base policy on the validation layouts yet: best/ holds the zero "
                       "residual (the base alone); train longer")
        print(out["note"], file=sys.stderr)
    if report is not None:
        out["final_eval"] = report(sac.policy_params(ts))
        if best_step == int(ts.env_steps):  # the final policy is the selected one: the same evaluation
            out["selected_eval"] = {"step": best_step, "same_as": "final_eval", **out["final_eval"]}
        else:
            out["selected_eval"] = {"step": best_step,
                                    **report(sac.policy_params(ckpt.restore(like=ts, best=True)))}
        out["base_eval"] = report(None)
        # the same layouts and base-noise seeds: each episode of the combined controller against the base's own
        if "outcomes" in out["base_eval"]:
            out["paired_vs_base"] = {k: paired_exact_test(out["base_eval"]["outcomes"], out[k]["outcomes"])
                                     for k in ("selected_eval", "final_eval")}
    return out
