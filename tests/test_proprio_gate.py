"""The positive-only proprioceptive gate: ranges from the successful windows alone (hand-computed), q_T = 0 for a
window that leaves them, the bank files carry it, the bank builder fits it and chooses eta on gated rewards, the
learner's reward applies it, and bad inputs are refused with the reason."""

from __future__ import annotations

import numpy as np
import pytest

from irr_jax.rewards import ReferenceBank
from irr_jax.rewards.proprio_gate import (
    PROPRIO_NAMES,
    ProprioGate,
    fit_proprio_gate,
    gate_passes,
    proprio_dims,
)

GRIP = PROPRIO_NAMES.index("gripper.width")


def _states(widths):
    s = np.zeros((len(widths), 3, 20), np.float32)
    s[:, :, GRIP] = np.asarray(widths, np.float32)[:, None]
    return s


def test_gate_ranges_are_the_successes_min_and_max_widened_by_the_margin():
    s = _states([0.050, 0.049, 0.046, 0.030])
    s[0, 1, GRIP] = 0.051  # a frame inside a window counts too
    gate = fit_proprio_gate(s, np.array([0, 0, 1, 1]), num_tasks=3, margin=0.001)
    assert gate.names == ("gripper.width",) and gate.dims == (GRIP,)
    assert gate.low[0][0] == pytest.approx(0.049 - 0.001) and gate.high[0][0] == pytest.approx(0.051 + 0.001)
    assert gate.low[1][0] == pytest.approx(0.030 - 0.001) and gate.high[1][0] == pytest.approx(0.046 + 0.001)
    assert np.isnan(gate.low[2][0])  # task 2: no reference
    low, high = gate.arrays()
    valid = np.ones(3, bool)
    inside, closed = np.full((3, 1), 0.0495, np.float32), np.full((3, 1), 0.029, np.float32)
    assert bool(gate_passes(inside, valid, low[0], high[0]))
    assert not bool(gate_passes(closed, valid, low[0], high[0]))
    assert not bool(gate_passes(inside, valid, low[2], high[2]))  # a task without references never passes
    one_out = inside.copy()
    one_out[1] = 0.029
    assert not bool(gate_passes(one_out, valid, low[0], high[0]))  # every window frame must be inside
    assert bool(gate_passes(one_out, np.array([True, False, True]), low[0], high[0]))  # invalid frames ignored
    assert not bool(gate_passes(inside, np.zeros(3, bool), low[0], high[0]))


def test_gate_refuses_bad_inputs():
    with pytest.raises(ValueError, match="unknown proprioceptive"):
        proprio_dims(["gripper"])
    with pytest.raises(ValueError, match="named twice"):
        proprio_dims(["tcp.z", "tcp.z"])
    with pytest.raises(ValueError, match=r"states must be \[n, m, 20\]"):
        fit_proprio_gate(np.zeros((4, 3, 7)), np.zeros(4, int), 1)
    with pytest.raises(ValueError, match="margin"):
        fit_proprio_gate(_states([0.05]), np.zeros(1, int), 1, margin=-1.0)
    with pytest.raises(ValueError, match="NaN"):
        fit_proprio_gate(_states([np.nan]), np.zeros(1, int), 1)


def test_bank_files_carry_the_gate(tmp_path):
    from irr_jax.encoders.embedding import EmbeddingSpec

    spec = EmbeddingSpec("toy", "0", "mean", "none", 8, 1e-6, 4)
    z = np.eye(4, dtype=np.float32)
    bank = ReferenceBank.from_endpoints(z, np.zeros(4, int), list("abcd"), ["0"] * 4, spec, 1).with_tau([0.1])
    gate = fit_proprio_gate(_states([0.05] * 4), np.zeros(4, int), 1, names=("gripper.width", "tcp.z"))
    bank.with_proprio_gate(gate).save(tmp_path / "b")
    back = ReferenceBank.load(tmp_path / "b")
    assert back.proprio_gate == gate
    bank.save(tmp_path / "plain")
    assert ReferenceBank.load(tmp_path / "plain").proprio_gate is None
    with pytest.raises(ValueError, match="ranges for 2 tasks"):
        bank.with_proprio_gate(ProprioGate(("tcp.z",), ((0.0,), (0.0,)), ((1.0,), (1.0,)), 0.0))


def test_builder_fits_the_gate_and_the_learner_reward_zeroes_a_closed_gripper(tmp_path):
    """A bank built with the gate: its range is the successful bank windows' widths; the learner's reward gives
    the same images 0 when the gripper is closed in the window and eq. 5's score when open; a window export
    carries the states, an export without them is refused for a gated bank."""
    import jax
    from test_demo_bank import _phi, _records

    from irr_jax.data import DatasetError
    from irr_jax.data.memory import InMemoryDemos
    from irr_jax.data.window_export import export_windows, load_demos
    from irr_jax.envs import TerminationCause
    from irr_jax.envs.config import NUM_TASK_IDS
    from irr_jax.rewards.demo_bank import DemoBankConfig, build_demo_bank
    from irr_jax.rewards.terminal import irr_bank_reward

    rng = np.random.default_rng(4)
    records = _records(rng)
    widths = rng.uniform(0.047, 0.05, len(records))
    for r, w in zip(records, widths, strict=True):
        r.state[:, GRIP] = w
    demos = InMemoryDemos(records, fps=5)
    cfg = DemoBankConfig(k=3, holdout_sessions=(2,), acceptance=0.8, batch=8, proprio_gate=("gripper.width",),
                         proprio_margin=0.001)
    bank, report = build_demo_bank(demos, _phi(), cfg)
    bank_w = [w for r, w in zip(records, widths, strict=True) if r.success and r.session != 2]
    assert bank.proprio_gate.low[0][0] == pytest.approx(min(bank_w) - 0.001, abs=1e-7)
    assert bank.proprio_gate.high[0][0] == pytest.approx(max(bank_w) + 0.001, abs=1e-7)
    assert report["proprio_gate"]["names"] == ["gripper.width"]
    plain, _ = build_demo_bank(demos, _phi(), DemoBankConfig(k=3, holdout_sessions=(2,), acceptance=0.8, batch=8))
    assert bank.tau == plain.tau and bank.eta == plain.eta  # every bank success is inside its own range

    reward = irr_bank_reward(_phi(), bank, k=3)
    window = np.stack([records[0].frames[-3:]])[0]
    obs = {"image": window, "task": np.broadcast_to(np.eye(NUM_TASK_IDS)[0], (3, NUM_TASK_IDS))}
    frame, win = jax.jit(jax.vmap(reward.frame)), jax.jit(reward.window)
    open_p, closed_p = records[0].state[-3:].copy(), records[0].state[-3:].copy()
    closed_p[:, GRIP] = 0.029
    r_open = float(win(frame({**obs, "proprio": open_p}), np.ones(3, bool), np.int32(TerminationCause.SUCCESS)))
    r_closed = float(win(frame({**obs, "proprio": closed_p}), np.ones(3, bool), np.int32(TerminationCause.TIMEOUT)))
    assert r_open > 0.0 and r_closed == 0.0

    export_windows(demos, tmp_path / "w")
    back = load_demos(tmp_path / "w")
    np.testing.assert_array_equal(back.window_states(0), records[0].state[-3:])
    got, _ = build_demo_bank(back, _phi(), cfg)
    assert got.proprio_gate == bank.proprio_gate
    z = np.load(tmp_path / "w.npz")
    np.savez_compressed(tmp_path / "old.npz", frames=z["frames"])  # an export from before the states
    (tmp_path / "old.json").write_text((tmp_path / "w.json").read_text())
    with pytest.raises(DatasetError, match="without the window states"):
        build_demo_bank(load_demos(tmp_path / "old"), _phi(), cfg)
    with pytest.raises(ValueError, match="unknown proprioceptive"):
        DemoBankConfig(proprio_gate=("grip",)).validate()


def test_disagreement_gallery_shows_each_kind(tmp_path):
    """`irr-jax calibrate --gallery`: one row per kind of disagreement, at most `per_kind` frames each."""
    import matplotlib.image as mpimg

    from irr_jax.envs import TerminationCause
    from irr_jax.experiments.agreement import write_gallery

    frames = np.random.default_rng(0).integers(0, 255, (6, 16, 16, 3)).astype(np.uint8)
    r = np.linspace(0.1, 0.9, 6).astype(np.float32)
    cause = np.full(6, int(TerminationCause.SUCCESS))
    found = {"false_negatives": [0, 1, 2], "false_positives": [5]}
    two = mpimg.imread(write_gallery(tmp_path / "g" / "two.png", frames, r, cause, found, per_kind=2))
    three = mpimg.imread(write_gallery(tmp_path / "g" / "three.png", frames, r, cause, found, per_kind=3))
    assert two.shape[0] == three.shape[0] and three.shape[1] > two.shape[1]  # one column per shown attempt
    assert three.std() > 0.05  # the frames are drawn (not a blank canvas)
