"""Residual SAC pieces: eq. 6 bounds, replay fidelity (the sampled delta survives S's clipping), SAC losses
against hand-computed values, truncation vs terminal targets, the tanh-Gaussian density."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State
from flax import struct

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


def test_residual_bounds_and_gripper():
    cfg = ResidualConfig(translation=0.01, rotation=0.05)
    a0 = jnp.array([0.02, 0.0, -0.01, 0.0, 0.1, 0.0, 1.0])
    out = residual_action(a0, jnp.array([1.0, -1.0, 3.0, 0.5, -7.0, 0.0]), cfg)
    np.testing.assert_allclose(out, [0.03, -0.01, 0.0, 0.025, 0.05, 0.0, 1.0], atol=1e-7)  # |delta| clipped to 1
    with pytest.raises(ValueError):
        residual_action(a0, jnp.zeros(7), cfg)


def test_replay_keeps_sampled_delta_when_S_clips(env, env_step, env_reset, eval_layouts):
    """The policy's delta goes to replay unchanged; the executed (clipped) action is stored beside it."""
    s = env_reset(eval_layouts[0], jax.random.PRNGKey(0))
    a0 = jnp.array([0.025, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0])
    delta = jnp.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    cmd = residual_action(a0, delta, ResidualConfig(translation=0.02))  # 0.045 m > S's 0.03 m bound
    s2 = env_step(s, cmd)
    assert bool(s2.pipeline_state.clipped)
    tr = {"obs": s.obs, "delta": delta, "a0": a0, "a_exec": s2.pipeline_state.a_exec,
          "clipped": s2.pipeline_state.clipped, "reward": s2.reward, "terminal": s2.done}
    buf = replay_insert(replay_init(tr, 4), jax.tree.map(lambda x: x[None], tr))
    got = replay_sample(buf, jax.random.PRNGKey(0), 1)
    np.testing.assert_array_equal(np.asarray(got["delta"][0]), np.asarray(delta))
    assert float(got["a_exec"][0, 0]) == pytest.approx(0.03, abs=1e-6) and bool(got["clipped"][0])


def test_replay_ring_wraps_and_bf16():
    ex = {"z": jnp.zeros(4), "i": jnp.int32(0)}
    buf = replay_init(ex, 5, bf16_fields=("z",))
    assert buf.data["z"].dtype == jnp.bfloat16
    for start in (0, 3, 6):
        rows = {"z": jnp.arange(start, start + 3, dtype=jnp.float32)[:, None] * jnp.ones(4),
                "i": jnp.arange(start, start + 3, dtype=jnp.int32)}
        buf = replay_insert(buf, rows)
    assert int(buf.size) == 5 and int(buf.position) == 4
    assert sorted(np.asarray(buf.data["i"]).tolist()) == [4, 5, 6, 7, 8]
    s = replay_sample(buf, jax.random.PRNGKey(1), 64)
    assert s["z"].dtype == jnp.float32 and set(np.asarray(s["i"]).tolist()) <= {4, 5, 6, 7, 8}
    np.testing.assert_allclose(np.asarray(s["z"][:, 0]), np.asarray(s["i"]), atol=0.05)
    with pytest.raises(ValueError, match="bf16_fields"):
        replay_init(ex, 5, bf16_fields=("nope",))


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


@struct.dataclass
class _ToyCell:
    p: jax.Array
    g: jax.Array
    a_exec: jax.Array
    clipped: jax.Array
    cause: jax.Array
    step: jax.Array


class _ToyReach:
    """A 6-D reach task with the env interface ResidualSAC uses: move p toward the goal g in `horizon` steps,
    reward -|p - g|^2 each step. The base policy overshoots every axis by a fixed bias the residual must learn."""

    class config:  # noqa: N801 - mirrors EnvConfig's one field the learner reads
        ctrl_dt = 0.2

    horizon = 8

    def state(self, p, g, t, reward, a):
        return State(pipeline_state=_ToyCell(p, g, a, jnp.bool_(False), jnp.int32(0), t), obs=p, reward=reward,
                     done=(t >= self.horizon).astype(jnp.float32), metrics={}, info={})

    def reset(self, rng):
        g = jax.random.uniform(rng, (6,), minval=-1, maxval=1)
        return self.state(jnp.zeros(6), g, jnp.int32(0), jnp.float32(0), jnp.zeros(7))

    def step(self, s, a):
        cs = s.pipeline_state
        p = cs.p + jnp.clip(a[:6], -0.5, 0.5)
        return self.state(p, cs.g, cs.step + 1, -jnp.sum((p - cs.g) ** 2), a)

    def policy_obs(self, s):
        return {"proprio": s.pipeline_state.p, "task": jnp.zeros(1), "privileged": s.pipeline_state.g}


def _biased_base(obs, rng):
    step = 0.5 * (obs["privileged"] - obs["proprio"]) + 0.3
    return jnp.tile(jnp.concatenate([step, jnp.zeros(1)])[None], (5, 1))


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
