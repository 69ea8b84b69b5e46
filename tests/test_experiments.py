"""Selection on validation layouts: the zero residual (the base alone) is the first best-so-far candidate, so a
run whose residual has not beaten the base hands out the base; the evaluation layouts are used once at the end."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_agents import _biased_base, _ToyReach

from irr_jax.agents.checkpoint import Checkpoints
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.experiments import RunSchedule, TrainingInterrupted, final_report, train_with_selection

CFG = SACConfig(num_envs=4, iterations_per_epoch=5, batch_size=8, buffer_capacity=64, hidden=(8,), execute=1,
                actor_warmup_updates=0)


def _fake_validation(scores):
    """A validation function that returns the given successes in turn (None: the base alone, scored 0.5)."""
    seen = []

    def validate(params):
        seen.append(params)
        s = 0.5 if params is None else scores[len([p for p in seen if p is not None]) - 1]
        return {"success_rate": s, "wilson95": [max(0.0, s - 0.1), min(1.0, s + 0.1)], "causes": {"success": 1}}

    return validate, seen


def _out_kernel(actor):
    return np.asarray(actor["params"]["mlp"]["out"]["kernel"])


@pytest.fixture(scope="module")
def toy():
    sac = ResidualSAC(_ToyReach(), _biased_base, CFG)
    return sac, jax.jit(sac.init), jax.jit(sac.epoch)


def test_best_is_the_base_until_a_residual_beats_it(toy, tmp_path):
    sac, init, epoch = toy
    validate, seen = _fake_validation([0.3, 0.4, 0.5])  # every residual below or equal to the base's 0.5
    ckpt = Checkpoints(tmp_path / "ckpt")
    rows, ts = train_with_selection(sac, epoch, init(jax.random.PRNGKey(0)), validate, ckpt,
                                    RunSchedule(epochs=3, eval_every=1), tmp_path / "log.jsonl", CFG)
    assert seen[0] is None and len(seen) == 4  # the base first, then one validation per epoch
    assert rows[0]["success"] == 0.5 and rows[0]["best"] and not any(r["best"] for r in rows[1:])
    assert np.abs(_out_kernel(ts.actor)).max() > 0  # the residual did train ...
    reported = []
    summary = final_report(sac, ts, ckpt, lambda params: reported.append(params) or {"success_rate": 0.0})
    assert summary["best_step"] == 0 and summary["residual_beats_base"] is False and "base alone" in summary["note"]
    # ... but the selected controller is the zero residual: the combined controller is exactly the base
    best = ckpt.restore(like=ts, best=True)
    assert np.all(_out_kernel(best.actor) == 0)
    obs = {"proprio": jnp.ones(6), "task": jnp.zeros(1), "privileged": jnp.zeros(6)}
    a0 = _biased_base(obs, None)[0]
    np.testing.assert_array_equal(np.asarray(sac.residual_policy(best)(obs, a0, None)), np.asarray(a0))
    # the evaluation layouts were used once for each of: the final policy, the selected one, the base
    assert len(reported) == 3 and reported[2] is None
    assert np.abs(_out_kernel(reported[0]["actor"])).max() > 0 and np.all(_out_kernel(reported[1]["actor"]) == 0)
    log = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["layouts"] for r in log] == ["validation"] * 4


def test_a_residual_that_beats_the_base_is_selected_and_resume_continues(toy, tmp_path):
    sac, init, epoch = toy
    validate, _ = _fake_validation([0.4, 0.8, 0.6, 0.7])
    ckpt = Checkpoints(tmp_path / "ckpt")
    rows, ts = train_with_selection(sac, epoch, init(jax.random.PRNGKey(0)), validate, ckpt,
                                    RunSchedule(epochs=2, eval_every=1), tmp_path / "log.jsonl", CFG)
    assert [r["best"] for r in rows] == [True, False, True]
    # --epochs is the run's total: the finished 2-epoch run resumed with 2 runs nothing more; with 4, two more
    rows1, ts1 = train_with_selection(sac, epoch, init(jax.random.PRNGKey(0)), validate, ckpt,
                                      RunSchedule(epochs=2, eval_every=1), tmp_path / "log.jsonl", CFG, resume=True)
    assert int(ts1.env_steps) == int(ts.env_steps) and len(rows1) == 3
    rows2, ts2 = train_with_selection(sac, epoch, init(jax.random.PRNGKey(0)), validate, ckpt,
                                      RunSchedule(epochs=4, eval_every=1), tmp_path / "log.jsonl", CFG, resume=True)
    assert int(ts2.env_steps) == 2 * int(ts.env_steps) and len(rows2) == 5
    summary = final_report(sac, ts2, ckpt, None)
    assert summary["residual_beats_base"] and summary["best_step"] == int(ts.env_steps)
    assert summary["best_validation_success"] == 0.8
    # selected (step of 0.8) != final: three evaluations; selected == final (the first run's end): two, one reused
    reported = []
    report = lambda params: reported.append(params) or {"success_rate": 0.1 * len(reported)}
    assert final_report(sac, ts2, ckpt, report)["selected_eval"]["success_rate"] == 0.2 and len(reported) == 3
    reported.clear()
    outcomes = ["1100", "1000"]  # the selected (= final) policy's episodes, then the base's: one improved
    report = lambda params: reported.append(params) or {"success_rate": 0.1 * len(reported),
                                                        "outcomes": outcomes[len(reported) - 1]}
    summary = final_report(sac, ckpt.restore(like=ts2, best=True), ckpt, report)
    assert summary["paired_vs_base"]["selected_eval"] == {"episodes": 4, "improved": 1, "worsened": 0, "p_value": 1.0}
    assert len(reported) == 2 and reported[1] is None  # the final(= selected) policy, then the base
    assert summary["selected_eval"]["same_as"] == "final_eval" and summary["selected_eval"]["success_rate"] == 0.1
    assert summary["selected_eval"]["step"] == int(ts.env_steps)
    with pytest.raises(ValueError, match="eval_every"):
        RunSchedule(eval_every=0)
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        train_with_selection(sac, epoch, ts, validate, Checkpoints(tmp_path / "empty"), RunSchedule(epochs=1),
                             tmp_path / "none.jsonl", CFG, resume=True)


def test_ctrl_c_checkpoints_the_last_logged_epoch_and_resume_finishes_the_run(toy, tmp_path):
    sac, init, epoch = toy
    calls = []

    def interrupted_epoch(ts):  # Ctrl-C arrives during the third epoch
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return epoch(ts)

    validate, _ = _fake_validation([0.6] * 8)
    ckpt, log = Checkpoints(tmp_path / "ckpt"), tmp_path / "log.jsonl"
    ts0 = init(jax.random.PRNGKey(0))
    with pytest.raises(TrainingInterrupted, match="continue with --resume") as err:
        train_with_selection(sac, interrupted_epoch, ts0, validate, ckpt, RunSchedule(epochs=4, eval_every=4),
                             log, CFG)
    per_epoch = CFG.num_envs * CFG.iterations_per_epoch
    assert err.value.step == 2 * per_epoch and ckpt.latest_step() == 2 * per_epoch  # two epochs were done
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["env_steps"] for r in rows] == [0, per_epoch, 2 * per_epoch]  # the log matches the checkpoint
    assert ckpt.latest_step(best=True) == 0  # the interrupt's checkpoint is no selection candidate
    rows2, ts2 = train_with_selection(sac, epoch, ts0, validate, ckpt, RunSchedule(epochs=4, eval_every=4), log, CFG,
                                      resume=True)
    assert int(ts2.env_steps) == 4 * per_epoch and [r["env_steps"] for r in rows2][-2:] == [3 * per_epoch,
                                                                                            4 * per_epoch]
    # the same total and the same evaluation schedule: the 4th epoch is the one evaluated, as without the stop
    assert ["success" in r for r in rows2] == [True, False, False, False, True]
    # the same four epochs without the interruption give the same learner state
    ts = ts0
    for _ in range(4):
        ts, _ = epoch(ts)
    for a, b in zip(jax.tree.leaves(ts2.actor), jax.tree.leaves(ts.actor), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_resume_after_a_kill_cuts_the_log_back_and_falls_back_past_a_truncated_checkpoint(toy, tmp_path, capsys):
    """Issue 46 point 3: a process killed after epoch 4's checkpoint was torn (its files garbled) and its log row
    written: --resume restores epoch 2's checkpoint, drops the orphan rows, and redoes epochs 3-4 on the same
    schedule to the same total, ending in the state of an uninterrupted run."""
    sac, init, epoch = toy
    validate, _ = _fake_validation([0.6] * 8)
    ckpt, log = Checkpoints(tmp_path / "ckpt"), tmp_path / "log.jsonl"
    ts0 = init(jax.random.PRNGKey(0))
    rows, ts = train_with_selection(sac, epoch, ts0, validate, ckpt, RunSchedule(epochs=4, eval_every=2), log, CFG)
    per_epoch = CFG.num_envs * CFG.iterations_per_epoch
    assert ckpt.latest_step() == 4 * per_epoch
    for f in (tmp_path / "ckpt" / str(4 * per_epoch)).rglob("*"):
        if f.is_file() and f.stat().st_size > 100:
            f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])  # truncated
    rows2, ts2 = train_with_selection(sac, epoch, ts0, validate, Checkpoints(tmp_path / "ckpt"),
                                      RunSchedule(epochs=4, eval_every=2), log, CFG, resume=True)
    assert "skipped a checkpoint that does not restore" in capsys.readouterr().err
    logged = [json.loads(line)["env_steps"] for line in log.read_text().splitlines()]
    assert logged == [0, per_epoch, 2 * per_epoch, 3 * per_epoch, 4 * per_epoch]  # no orphan or repeated rows
    assert ["success" in r for r in rows2] == [True, False, True, False, True]
    for a, b in zip(jax.tree.leaves(ts2.actor), jax.tree.leaves(ts.actor), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert Checkpoints(tmp_path / "ckpt").latest_step() == 4 * per_epoch  # saved again, intact
    for step in Checkpoints(tmp_path / "ckpt").mgr.all_steps():  # none restores: a clear error, no traceback
        for f in (tmp_path / "ckpt" / str(step)).rglob("*"):
            if f.is_file() and f.stat().st_size > 100:
                f.write_bytes(b"\0" * 16)
    from irr_jax.agents.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match="cannot be restored"):
        train_with_selection(sac, epoch, ts0, validate, Checkpoints(tmp_path / "ckpt"),
                             RunSchedule(epochs=4, eval_every=2), log, CFG, resume=True)


def test_resume_does_not_charge_the_recompilation_to_the_time_budget(toy, tmp_path):
    """Issue 46 point 3: a jitted epoch is compiled before the resumed clock starts (here a compilation that takes
    1 s): the first resumed epoch's row is not 1 s later than the restored one."""
    import time

    sac, init, epoch = toy
    validate, _ = _fake_validation([0.6] * 8)
    ckpt, log = Checkpoints(tmp_path / "ckpt"), tmp_path / "log.jsonl"
    ts0 = init(jax.random.PRNGKey(0))
    train_with_selection(sac, epoch, ts0, validate, ckpt, RunSchedule(epochs=1, eval_every=1), log, CFG)

    class SlowToCompile:
        """A jitted epoch whose compilation takes 1 s."""

        def __call__(self, ts):
            return self.lower(ts).compile()(ts)

        def lower(self, ts):
            lowered = epoch.lower(ts)

            class Lowered:
                def compile(self):
                    time.sleep(1.0)
                    return lowered.compile()
            return Lowered()

    rows, _ = train_with_selection(sac, SlowToCompile(), ts0, validate, ckpt, RunSchedule(epochs=2, eval_every=1),
                                   log, CFG, resume=True)
    assert len(rows) == 3 and rows[2]["wall_s"] - rows[1]["wall_s"] < 0.5, [r["wall_s"] for r in rows]
