"""Residual SAC pieces: eq. 7 bounds, replay fidelity (the sampled delta survives S's clipping), SAC losses
against hand-computed values, truncation vs terminal targets, the tanh-Gaussian density."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.agents import (
    Actor,
    DoubleCritic,
    ResidualConfig,
    actor_loss,
    alpha_loss,
    critic_loss,
    replay_init,
    replay_insert,
    replay_sample,
    residual_action,
    tanh_gaussian_sample,
)
from irr_jax.agents.toy_reach import ToyReach, biased_reach_base


def test_residual_bounds_and_gripper():
    cfg = ResidualConfig(translation=0.01, rotation=0.05)
    a0 = jnp.array([0.02, 0.0, -0.01, 0.0, 0.1, 0.0, 1.0])
    out = residual_action(a0, jnp.array([1.0, -1.0, 3.0, 0.5, -7.0, 0.0]), cfg)
    np.testing.assert_allclose(out, [0.03, -0.01, 0.0, 0.025, 0.05, 0.0, 1.0], atol=1e-7)  # |delta| clipped to 1
    with pytest.raises(ValueError):
        residual_action(a0, jnp.zeros(7), cfg)
    # a translation-only residual (B_rot = 0) leaves a0's rotation as it is; a negative or NaN bound is refused
    out = residual_action(a0, jnp.array([1.0, 0.0, 0.0, 1.0, -1.0, 1.0]), ResidualConfig(0.01, 0.0))
    np.testing.assert_allclose(out, [0.03, 0.0, -0.01, 0.0, 0.1, 0.0, 1.0], atol=1e-7)
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="ResidualConfig.rotation"):
            ResidualConfig(0.01, bad)


def test_replay_keeps_sampled_delta_when_S_clips(env):
    """The learner's own env step on the real cell, with a residual that S must clip: replay holds the sampled
    delta (not the clipped command), the executed action is S's clipped one, and the clip flag is set."""
    from irr_jax.agents.networks import tanh_gaussian_sample
    from irr_jax.agents.sac import ResidualSAC, SACConfig, features
    from irr_jax.policies import imperfect_policy

    # B = 50 mm per step on translation, above S's 30 mm bound; the actor is pushed to delta_x ~ +1
    cfg = SACConfig(num_envs=2, batch_size=2, buffer_capacity=8, hidden=(8,), init_log_std=-3.0,
                    residual=ResidualConfig(translation=0.05, rotation=0.1))
    sac = ResidualSAC(env, imperfect_policy, cfg)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    out = ts.actor["params"]["mlp"]["out"]
    ts = ts.replace(actor={"params": {**ts.actor["params"], "mlp": {
        **ts.actor["params"]["mlp"], "out": {**out, "bias": out["bias"].at[0].set(3.0)}}}})
    # the delta the step must sample, recomputed from the same key, features and actor
    _, k_act, *_ = jax.random.split(ts.rng, 5)
    a0 = ts.chunk[jnp.arange(2), ts.chunk_index]
    x = ts.normalizer(features(ts.obs, a0, cfg.sim_only_features, cfg.time_feature))
    mean, log_std = sac.actor.apply(ts.actor, x)
    want_delta, _ = tanh_gaussian_sample(mean, log_std, k_act)
    ts2, _ = jax.jit(sac._env_step)(ts)
    d = jax.tree.map(np.asarray, ts2.replay.data)
    np.testing.assert_allclose(d["delta"][0], np.asarray(want_delta), atol=1e-6)
    assert np.all(d["delta"][0][:, 0] > 0.99)  # the policy asked for ~ +50 mm ...
    np.testing.assert_allclose(d["a0"][0], np.asarray(a0), atol=1e-7)
    assert np.all(d["clipped"][0])  # ... S clipped it ...
    assert np.all(np.abs(d["a_exec"][0][:, 0] - 0.03) < 1e-6)  # ... to its 30 mm bound, which was executed
    cmd = np.asarray(residual_action(a0, want_delta, cfg.residual))
    assert np.all(cmd[:, 0] > 0.045)  # the command (a0 + B delta) was not what got stored as executed


def test_replay_ring_wraps_and_bf16():
    ex = {"z": jnp.zeros(4), "i": jnp.int32(0)}
    buf = replay_init(ex, 11, width=2, bf16_fields=("z",))  # 5 slots of 2 envs
    assert buf.data["z"].dtype == jnp.bfloat16 and buf.capacity == 10
    for step in range(7):  # row value = 10 * step + env
        rows = {"z": (10.0 * step + jnp.arange(2.0))[:, None] * jnp.ones(4), "i": 10 * step + jnp.arange(2)}
        buf = replay_insert(buf, rows)
    assert int(buf.size) == 5 and int(buf.position) == 2
    kept = {10 * s + e for s in range(2, 7) for e in range(2)}
    assert set(np.asarray(buf.data["i"]).ravel().tolist()) == kept
    for b in (64, 1):  # batch a multiple of the width, and a divisor of it
        s = replay_sample(buf, jax.random.PRNGKey(1), b)
        assert s["z"].dtype == jnp.float32 and set(np.asarray(s["i"]).tolist()) <= kept
        np.testing.assert_allclose(np.asarray(s["z"][:, 0]), np.asarray(s["i"]), rtol=0.01)
    env_of = np.asarray(replay_sample(buf, jax.random.PRNGKey(2), 64)["i"]) % 10
    assert (env_of == 0).sum() == 32  # stratified over envs
    with pytest.raises(ValueError, match="bf16_fields"):
        replay_init(ex, 5, bf16_fields=("nope",))
    with pytest.raises(ValueError, match="width"):
        replay_insert(buf, {"z": jnp.zeros((3, 4)), "i": jnp.zeros(3, jnp.int32)})
    with pytest.raises(ValueError, match="multiple"):
        replay_sample(buf, jax.random.PRNGKey(1), 3)


def test_replay_n_step_returns_stop_at_episode_end():
    """3-step returns on one env: r = 1, 2, 4, 8, ... with done after the 3rd step (a truncation) and the 5th
    (a terminal); targets must stop at each end and take next_obs / terminal there."""
    from irr_jax.agents.replay import replay_ready

    ex = {"obs": jnp.zeros(1), "next_obs": jnp.zeros(1), "reward": jnp.float32(0), "done": jnp.float32(0),
          "terminal": jnp.float32(0)}
    buf = replay_init(ex, 16, width=1)
    dones, terms = [0, 0, 1, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0, 0]
    for t in range(7):
        buf = replay_insert(buf, {"obs": jnp.array([[t]], jnp.float32), "next_obs": jnp.array([[t + 1]], jnp.float32),
                                  "reward": jnp.array([2.0**t]), "done": jnp.array([float(dones[t])]),
                                  "terminal": jnp.array([float(terms[t])])})
    assert bool(replay_ready(buf, 1, 3)) and not bool(replay_ready(replay_init(ex, 16), 1, 3))
    g = 0.5
    s = replay_sample(buf, jax.random.PRNGKey(0), 256 * 1, n_step=3, gamma=g)
    t0 = np.asarray(s["obs"][:, 0]).astype(int)
    assert set(t0.tolist()) == {0, 1, 2, 3, 4}  # slots 5 and 6 lack 2 written successors
    expect = {0: (1 + g * 2 + g**2 * 4, 3, 0, 3), 1: (2 + g * 4, 3, 0, 2), 2: (4, 3, 0, 1),
              3: (8 + g * 16, 5, 1, 2), 4: (16, 5, 1, 1)}
    for t, (ret, nxt, term, m) in expect.items():
        row = np.flatnonzero(t0 == t)[0]
        assert float(s["reward"][row]) == pytest.approx(ret)
        assert float(s["next_obs"][row, 0]) == nxt and float(s["terminal"][row]) == term
        assert float(s["discount"][row]) == pytest.approx(g**m)


# Known functions for hand-computed losses: Q_i(s, a) = (i + 1) * (sum s + sum a); the "policy" returns
# a' = 0.5 for every component with log-density -1.
def q_fn(params, obs, act):
    base = jnp.sum(obs, -1) + jnp.sum(act, -1)
    return jnp.stack([base * params["w"][0], base * params["w"][1]])


def sample_fn(params, obs, rng):
    return jnp.full(obs.shape[:-1] + (2,), 0.5), jnp.full(obs.shape[:-1], -1.0)


def test_critic_loss_hand_computed_and_truncation_bootstraps():
    batch = {"obs": jnp.array([[1.0, 0.0], [0.0, 2.0]]), "action": jnp.array([[0.0, 1.0], [1.0, 1.0]]),
             "reward": jnp.array([1.0, 0.0]), "next_obs": jnp.array([[1.0, 1.0], [0.0, 0.0]]),
             "terminal": jnp.array([0.0, 1.0])}
    params, target = {"w": jnp.array([1.0, 2.0])}, {"w": jnp.array([1.0, 1.5])}
    loss, info = critic_loss(params, target, None, 0.2, batch, jax.random.PRNGKey(0), q_fn, sample_fn, 0.9)
    # row 0 (truncated or mid-episode: bootstraps): next Q = min(1, 1.5) * (2 + 1) = 3; minus alpha*logp = +0.2
    # y0 = 1 + 0.9 * 3.2 = 3.88; row 1 (terminal): y1 = 0
    y = np.array([3.88, 0.0])
    q = np.array([[2.0, 4.0], [4.0, 8.0]])  # Q_1 = sum, Q_2 = 2 * sum; sums are 2 and 4
    expected = 0.5 * ((q - y) ** 2).mean(axis=1).sum()
    assert float(loss) == pytest.approx(expected, rel=1e-6)
    assert float(info["target"]) == pytest.approx(y.mean(), rel=1e-6)


def test_actor_and_alpha_losses_hand_computed():
    obs = jnp.array([[1.0, 2.0]])
    loss, logp = actor_loss(None, {"w": jnp.array([1.0, 3.0])}, 0.5, obs, jax.random.PRNGKey(0), q_fn, sample_fn)
    assert float(loss) == pytest.approx(0.5 * -1.0 - 4.0)  # min Q = 1 * (3 + 1)
    pen, _ = actor_loss(None, {"w": jnp.array([1.0, 3.0])}, 0.5, obs, jax.random.PRNGKey(0), q_fn, sample_fn, 2.0)
    assert float(pen) == pytest.approx(0.5 * -1.0 - 4.0 + 2.0 * (0.25 + 0.25))  # lambda |a|^2, a = (0.5, 0.5)
    assert float(alpha_loss(jnp.log(0.5), logp, target_entropy=-2.0)) == pytest.approx(-np.log(0.5) * -3.0)


def test_tanh_gaussian_density_and_networks():
    mean, log_std = jnp.array([[0.3, -0.2]]), jnp.array([[-0.5, 0.1]])
    a, logp = tanh_gaussian_sample(mean, log_std, jax.random.PRNGKey(0))
    eps = jax.random.normal(jax.random.PRNGKey(0), mean.shape)
    u = mean + jnp.exp(log_std) * eps
    ref = (-0.5 * eps**2 - log_std - 0.5 * np.log(2 * np.pi)).sum() - np.log(1 - np.tanh(u) ** 2).sum()
    assert float(logp[0]) == pytest.approx(float(ref), rel=1e-5)
    assert np.all(np.abs(np.asarray(a)) < 1)
    actor, critic = Actor(6, (32, 32), layer_norm=True), DoubleCritic((32, 32), layer_norm=True)
    obs = jnp.ones((3, 10))
    pa = actor.init(jax.random.PRNGKey(0), obs)
    m, ls = actor.apply(pa, obs)
    assert m.shape == (3, 6) and float(ls.max()) <= 2.0
    pc = critic.init(jax.random.PRNGKey(1), obs, jnp.zeros((3, 6)))
    assert critic.apply(pc, obs, jnp.zeros((3, 6))).shape == (2, 3)


# the toy reach task lives in the library (the multi-process check uses it too)
_ToyReach, _biased_base = ToyReach, biased_reach_base


def test_residual_sac_learns_tiny_task():
    from irr_jax.agents.sac import SACConfig, train

    env = _ToyReach()
    cfg = SACConfig(num_envs=32, epochs=6, iterations_per_epoch=100, batch_size=256, buffer_capacity=20_000,
                    hidden=(64, 64), execute=1, residual=ResidualConfig(translation=0.4, rotation=0.4),
                    learning_rate=1e-3, init_alpha=0.02, gamma=0.9, actor_warmup_updates=100)
    sac, ts = train(env, _biased_base, cfg)
    policy = sac.residual_policy(ts)

    def final_error(use_residual: bool, goals):
        def run(g):
            s = env.state(jnp.zeros(6), g, jnp.int32(0), jnp.float32(0), jnp.zeros(7))
            for _ in range(env.horizon):
                obs = env.policy_obs(s)
                a0 = _biased_base(obs, None)[0]
                s = env.step(s, policy(obs, a0, None) if use_residual else a0)
            return jnp.sum((s.pipeline_state.p - g) ** 2)

        return float(jnp.mean(jax.vmap(run)(goals)))

    goals = jax.random.uniform(jax.random.PRNGKey(9), (64, 6), minval=-1, maxval=1)
    base, learned = final_error(False, goals), final_error(True, goals)
    assert learned < 0.3 * base, (base, learned)


def test_training_iteration_traced_once():
    from irr_jax.agents.sac import ResidualSAC, SACConfig

    sac = ResidualSAC(_ToyReach(), _biased_base, SACConfig(num_envs=4, iterations_per_epoch=3, batch_size=8,
                                                           buffer_capacity=64, hidden=(8,), execute=1))
    traces = []
    step = sac._env_step
    sac._env_step = lambda ts: (traces.append(1), step(ts))[1]
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    epoch = jax.jit(sac.epoch)
    ts, _ = epoch(ts)
    ts, _ = epoch(ts)
    assert len(traces) == 1 and int(ts.env_steps) == 2 * 3 * 4 and int(ts.updates) > 0


def _epoch_counting_queries(env, base, cfg):
    """One compiled epoch after init; returns (state, batched base-policy calls made during the epoch)."""
    from irr_jax.agents.sac import ResidualSAC

    calls = []

    def counted(obs, rng):
        jax.debug.callback(lambda: calls.append(1))
        return base(obs, rng)

    sac = ResidualSAC(env, counted, cfg)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(0))
    calls.clear()
    ts, _ = jax.jit(sac.epoch)(ts)
    jax.effects_barrier()
    return ts, len(calls)


def test_next_features_are_the_next_steps_features_one_query_per_step():
    """x' stored for a step is exactly the x the controller acts on at the next step (same obs, same a0), with a
    stochastic base policy: the base is queried once per step, so no second, different draw enters x'."""
    from irr_jax.agents.sac import SACConfig

    def noisy_base(obs, rng):
        return _biased_base(obs, rng) + 0.1 * jax.random.normal(rng, (5, 7))

    ts, calls = _epoch_counting_queries(_ToyReach(), noisy_base, SACConfig(
        num_envs=4, iterations_per_epoch=12, batch_size=8, buffer_capacity=64, hidden=(8,), execute=2))
    assert calls == 12  # one batched base query per step (the terminal-state query: only on truncations)
    d = jax.tree.map(np.asarray, ts.replay.data)
    live = d["done"][:11] == 0
    np.testing.assert_array_equal(d["next_obs"][:11][live], d["obs"][1:12][live])
    # a0 is in the features (last 7): chunks advance every 2 steps and differ between queries
    assert not np.allclose(d["a0"][0:10:2], d["a0"][2:12:2])
    # after an episode end the stored x' is the terminal state's (p = the executed motion), not the reset state
    done = d["done"][:12] > 0
    assert done.any() and np.all(np.abs(d["next_obs"][:12][done][:, 6:12]).sum(-1) > 0)


def test_truncated_episodes_get_a_real_next_query():
    """At a time-limit truncation (which bootstraps) the base is queried on the terminal state for x' only."""
    from irr_jax.agents.sac import SACConfig

    class Truncating(_ToyReach):
        def state(self, p, g, t, reward, a):
            s = super().state(p, g, t, reward, a)
            return s.replace(info={"truncation": s.done})

    ts, calls = _epoch_counting_queries(Truncating(), _biased_base, SACConfig(
        num_envs=3, iterations_per_epoch=12, batch_size=6, buffer_capacity=48, hidden=(8,), execute=1))
    d = jax.tree.map(np.asarray, ts.replay.data)
    ends = d["truncated"][:12] > 0
    assert ends.any() and not (d["terminal"][:12] > 0).any()
    assert calls == 12 + int(ends.any(axis=1).sum())  # the extra query only in steps with a truncation
    # x' of a truncated transition: the terminal state's p and the base's a0 for that state (execute=1: spent)
    x_next = d["next_obs"][:12][ends]
    want = np.asarray(jax.vmap(lambda x: _biased_base({"privileged": x[:6], "proprio": x[6:12]}, None)[0])(
        jnp.asarray(x_next)))
    np.testing.assert_allclose(x_next[:, -7:], want, atol=1e-6)


def test_config_round_trips_through_checkpoint_json():
    import dataclasses

    from irr_jax.agents.checkpoint import _json
    from irr_jax.agents.sac_config import SACConfig, config_from_dict

    cfg = SACConfig(num_envs=8, hidden=(32, 16), residual=ResidualConfig(0.02, 0.2), time_feature=True, n_step=7)
    assert config_from_dict(json.loads(json.dumps(_json(cfg)))) == cfg
    with pytest.raises(ValueError, match="lacks"):
        config_from_dict({**dataclasses.asdict(cfg), "future_field": 1})


def test_multi_device_matches_single_device():
    """Envs and batches sharded over 2 (forced host) devices give the single-device numbers."""
    import json
    import os
    import pathlib
    import subprocess
    import sys

    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2".strip()  # + conftest's
    env = {**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"}
    helper = pathlib.Path(__file__).parent / "_multidevice_helper.py"
    res = subprocess.run([sys.executable, str(helper)], env=env, capture_output=True, text=True, check=True)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2 and out["env_devices_2"] == 2 and out["env_devices_1"] == 1
    assert "data" in out["replay_sharding_2"]
    assert out["updates"][0] == out["updates"][1] > 0 and out["moved"] > 1e-3
    assert out["actor"] < 1e-4 and out["critic"] < 1e-4 and out["replay"] < 1e-4, out


def test_terminal_reward_slot_writes_r_T_at_episode_end():
    """A pluggable window reward replaces the env's: 0 before the end, window(records) at the end."""
    from irr_jax.agents.sac import ResidualSAC, SACConfig
    from irr_jax.rewards.terminal import TerminalReward

    # toy: every state is a "window frame"; r_T = the last frame's -|p - g|^2 (the env's own last reward)
    reward = TerminalReward("toy", frame=lambda o: -jnp.sum((o["proprio"] - o["privileged"]) ** 2),
                            window=lambda rec, valid, cause: rec[0] * 0 + rec[jnp.sum(valid) - 1])
    env = _ToyReach()
    env.config = type("C", (), {"ctrl_dt": 0.2, "window_steps": env.horizon})
    cfg = SACConfig(num_envs=4, iterations_per_epoch=20, batch_size=8, buffer_capacity=4 * 40, hidden=(8,),
                    execute=1)
    sac = ResidualSAC(env, _biased_base, cfg, reward=reward)
    init, epoch = sac.compiled()
    ts, _ = epoch(init(jax.random.PRNGKey(0)))
    d = jax.tree.map(np.asarray, ts.replay.data)
    done = d["done"][:20] > 0
    assert done.sum() == 2 * 4  # 20 steps of 8-step episodes
    assert np.all(d["reward"][:20][~done] == 0.0) and np.all(d["reward"][:20][done] < 0)
    # r_T equals the env's own final reward -|p_T - g|^2 recomputed from the stored next observation
    p_next = d["next_obs"][:20][done][:, 6:12]  # features: [privileged g (6) | proprio p (6) | task | a0]
    g = d["next_obs"][:20][done][:, 0:6]
    np.testing.assert_allclose(d["reward"][:20][done], -np.sum((p_next - g) ** 2, -1), rtol=1e-5)
    assert int(ts.window_count.max()) < env.horizon  # counts restart with each episode


def test_window_rewards_oracle_geometric():
    from irr_jax.envs.config import TABLE_HEIGHT
    from irr_jax.envs.termination import CUBE_HALF, TerminationCause
    from irr_jax.rewards.terminal import geometric_reward, irr_reward, oracle_reward

    priv = jnp.zeros(17).at[0:3].set(jnp.array([0.4, 0.1, TABLE_HEIGHT + CUBE_HALF])).at[10:12].set(
        jnp.array([0.4, 0.1]))
    geo = geometric_reward(sigma=0.05)
    rec = jnp.stack([geo.frame({"privileged": priv}), geo.frame({"privileged": priv.at[0].add(0.05)})])
    assert float(rec[0]) == pytest.approx(1.0) and float(rec[1]) == pytest.approx(np.exp(-1.0), rel=1e-5)
    ok = jnp.ones(2, bool)
    assert float(geo.window(rec, ok, jnp.int32(TerminationCause.FAILURE))) == pytest.approx(np.exp(-1.0), rel=1e-5)
    assert float(geo.window(rec, ok, jnp.int32(TerminationCause.ABORT_FORCE))) == 0.0
    assert float(geo.window(rec, jnp.array([True, False]), jnp.int32(1))) == 0.0
    orc = oracle_reward()
    assert float(orc.window(None, ok, jnp.int32(TerminationCause.SUCCESS))) == 1.0
    assert float(orc.window(None, ok, jnp.int32(TerminationCause.TIMEOUT))) == 0.0
    bank = jax.random.normal(jax.random.PRNGKey(0), (16, 8))
    bank = bank / jnp.linalg.norm(bank, axis=-1, keepdims=True)
    irr = irr_reward(lambda img: bank[0], bank, k=1, tau=0.1)
    z = jnp.stack([irr.frame({"image": jnp.zeros((4, 4, 3), jnp.uint8)})] * 2)
    assert irr.needs_image and float(irr.window(z, ok, jnp.int32(1))) == pytest.approx(1.0)
    assert float(irr.window(z, ok, jnp.int32(TerminationCause.ABORT_SINGULARITY))) == 0.0
