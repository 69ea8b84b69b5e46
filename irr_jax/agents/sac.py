"""Residual SAC on a batched env: one compiled training iteration (step every env, insert, update), scanned.

    result = train(env, base_policy, SACConfig(num_envs=256), progress_fn=print)

The base policy pi_0 predicts chunks (OFT: `horizon` actions, `execute` of them run before the next query);
at every control step the actor picks delta ~ pi_theta(. | features) and the env runs S(a0 + B delta) (eq. 6).
Features: [privileged (sim-only stand-in for z_t) | proprio p_t | task one-hot g | a0], normalized by running
statistics that are part of the training state. Replay stores the sampled delta (never the clipped command),
the executed action, a0, whether S clipped, the env time stamp, the termination cause, the reward and the
terminal flag (time-limit truncations, info["truncation"], bootstrap). Python only loops over epochs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import optax
from flax import struct

from irr_jax.agents.losses import actor_loss, alpha_loss, critic_loss
from irr_jax.agents.networks import Actor, DoubleCritic, deterministic, tanh_gaussian_sample
from irr_jax.agents.replay import ReplayState, replay_init, replay_insert, replay_sample
from irr_jax.agents.residual import ResidualConfig, residual_action


@dataclasses.dataclass(frozen=True)
class SACConfig:
    num_envs: int = 64
    epochs: int = 10
    iterations_per_epoch: int = 50  # env steps (all envs) per compiled call
    updates_per_iteration: int = 1  # update-to-data ratio (gradient steps per batched env step)
    batch_size: int = 256
    buffer_capacity: int = 100_000
    actor_warmup_updates: int = 1000  # critic-only updates first: an untrained critic must not steer the residual
    gamma: float = 0.99
    tau: float = 0.005
    learning_rate: float = 3e-4
    hidden: tuple[int, ...] = (256, 256)
    layer_norm: bool = True
    init_alpha: float = 0.1
    execute: int = 2  # base-policy chunk actions executed per query
    residual: ResidualConfig = ResidualConfig()
    sim_only_features: bool = True  # privileged poses stand in for z_t: such a policy must not be exported
    seed: int = 0


@struct.dataclass
class Normalizer:
    mean: jax.Array
    var: jax.Array
    count: jax.Array

    def __call__(self, x):
        return (x - self.mean) / jnp.sqrt(self.var + 1e-6)

    def update(self, batch):
        n = batch.shape[0]
        tot = self.count + n
        delta = batch.mean(0) - self.mean
        mean = self.mean + delta * n / tot
        var = (self.var * self.count + batch.var(0) * n + delta**2 * self.count * n / tot) / tot
        return Normalizer(mean, var, tot)


@struct.dataclass
class TrainState:
    actor: dict
    critic: dict
    target: dict
    log_alpha: jax.Array
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState
    normalizer: Normalizer
    replay: ReplayState
    env_state: object
    chunk: jax.Array  # [N, H, 7] current base-policy chunk
    chunk_index: jax.Array  # [N] int32: next action of the chunk per env
    rng: jax.Array
    env_steps: jax.Array
    updates: jax.Array


def features(obs: dict, a0: jax.Array, sim_only: bool) -> jax.Array:
    parts = ([obs["privileged"]] if sim_only else []) + [obs["proprio"], obs["task"], a0]
    return jnp.concatenate(parts, axis=-1)


class ResidualSAC:
    """Holds the static pieces (env, base policy, networks, optimizers) of one training run."""

    def __init__(self, env, base_policy: Callable, config: SACConfig):
        if config.batch_size > config.buffer_capacity:
            raise ValueError(f"batch_size {config.batch_size} exceeds buffer_capacity {config.buffer_capacity}")
        self.env, self.base, self.c = env, base_policy, config
        self.actor = Actor(6, config.hidden, config.layer_norm)
        self.critic = DoubleCritic(config.hidden, config.layer_norm)
        self.opt = optax.adam(config.learning_rate)
        self.target_entropy = -6.0

    # --- pieces --------------------------------------------------------------------------------------
    def _sample(self, params, x, rng):
        mean, log_std = self.actor.apply(params, x)
        return tanh_gaussian_sample(mean, log_std, rng)

    def _q(self, params, x, a):
        return self.critic.apply(params, x, a)

    def _query(self, env_state, rng):
        obs = jax.vmap(self.env.policy_obs)(env_state)
        return jax.vmap(self.base)(obs, jax.random.split(rng, env_state.done.shape[0])), obs

    def init(self, rng: jax.Array) -> TrainState:
        c = self.c
        k_env, k_a, k_c, k_q, k_run = jax.random.split(rng, 5)
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, c.num_envs))
        chunk, obs = self._query(env_state, k_q)
        x = features(obs, chunk[:, 0], c.sim_only_features)
        actor = self.actor.init(k_a, x)
        critic = self.critic.init(k_c, x, jnp.zeros((c.num_envs, 6)))
        log_alpha = jnp.log(jnp.float32(c.init_alpha))
        example = {"obs": x[0], "next_obs": x[0], "delta": jnp.zeros(6), "a0": jnp.zeros(7), "a_exec": jnp.zeros(7),
                   "clipped": jnp.bool_(False), "reward": jnp.float32(0), "terminal": jnp.float32(0),
                   "truncated": jnp.float32(0), "cause": jnp.int32(0), "stamp": jnp.float32(0)}
        norm = Normalizer(jnp.zeros(x.shape[-1]), jnp.ones(x.shape[-1]), jnp.float32(1e-4))
        return TrainState(actor, critic, critic, log_alpha, self.opt.init(actor), self.opt.init(critic),
                          self.opt.init(log_alpha), norm, replay_init(example, c.buffer_capacity), env_state, chunk,
                          jnp.zeros(c.num_envs, jnp.int32), k_run, jnp.int32(0), jnp.int32(0))

    def _env_step(self, ts: TrainState) -> tuple[TrainState, dict]:
        c = self.c
        n = c.num_envs
        rng, k_q, k_act, k_reset, k_q2 = jax.random.split(ts.rng, 5)
        rows = jnp.arange(n)
        requery = ts.chunk_index >= c.execute  # [N]: per env, a fresh chunk every `execute` steps
        new_chunk, obs = self._query(ts.env_state, k_q)
        chunk = jnp.where(requery[:, None, None], new_chunk, ts.chunk)
        index = jnp.where(requery, 0, ts.chunk_index)
        a0 = chunk[rows, index]
        x = features(obs, a0, c.sim_only_features)
        delta, _ = self._sample(ts.actor, ts.normalizer(x), k_act)
        stepped = jax.vmap(self.env.step)(ts.env_state, residual_action(a0, delta, c.residual))
        # features of the next state use the a0 the controller would see there (same chunk or a new query)
        next_chunk, next_obs = self._query(stepped, k_q2)
        nxt = index + 1
        a0_next = jnp.where((nxt < c.execute)[:, None], chunk[rows, jnp.minimum(nxt, chunk.shape[1] - 1)],
                            next_chunk[:, 0])
        x_next = features(next_obs, a0_next, c.sim_only_features)
        cs = stepped.pipeline_state
        truncated = stepped.info.get("truncation", jnp.zeros_like(stepped.done))
        tr = {"obs": x, "next_obs": x_next, "delta": delta, "a0": a0, "a_exec": cs.a_exec, "clipped": cs.clipped,
              "reward": stepped.reward, "terminal": stepped.done * (1 - truncated), "truncated": truncated,
              "cause": cs.cause, "stamp": cs.step.astype(jnp.float32) * self.env.config.ctrl_dt}
        done = stepped.done > 0
        fresh = jax.vmap(self.env.reset)(jax.random.split(k_reset, n))
        env_state = jax.tree.map(
            lambda a, b: jnp.where(jnp.reshape(done, done.shape + (1,) * (a.ndim - 1)), a, b), fresh, stepped)
        index = jnp.where(done, c.execute, nxt)  # a reset env queries the base policy on its first step
        ts = ts.replace(env_state=env_state, chunk=chunk, chunk_index=index, rng=rng,
                        replay=replay_insert(ts.replay, tr), normalizer=ts.normalizer.update(x),
                        env_steps=ts.env_steps + n)
        successes = jnp.sum(done & (cs.cause == 1)).astype(jnp.float32)
        return ts, {"reward": stepped.reward.mean(), "episodes": stepped.done.sum(), "successes": successes}

    def _update(self, ts: TrainState) -> tuple[TrainState, dict]:
        c = self.c
        rng, k_s, k_c, k_a = jax.random.split(ts.rng, 4)
        b = replay_sample(ts.replay, k_s, c.batch_size)
        batch = {"obs": ts.normalizer(b["obs"]), "next_obs": ts.normalizer(b["next_obs"]), "action": b["delta"],
                 "reward": b["reward"], "terminal": b["terminal"]}
        alpha = jnp.exp(ts.log_alpha)
        (lc, info), gc = jax.value_and_grad(critic_loss, has_aux=True)(
            ts.critic, ts.target, ts.actor, alpha, batch, k_c, self._q, self._sample, c.gamma)
        upd, critic_opt = self.opt.update(gc, ts.critic_opt, ts.critic)
        critic = optax.apply_updates(ts.critic, upd)
        (la, logp), ga = jax.value_and_grad(actor_loss, has_aux=True)(
            ts.actor, critic, alpha, batch["obs"], k_a, self._q, self._sample)
        upd, actor_opt = self.opt.update(ga, ts.actor_opt, ts.actor)
        warm = ts.updates >= c.actor_warmup_updates
        keep = lambda new, old: jax.tree.map(lambda n, o: jnp.where(warm, n, o), new, old)
        actor, actor_opt = keep(optax.apply_updates(ts.actor, upd), ts.actor), keep(actor_opt, ts.actor_opt)
        lal, gal = jax.value_and_grad(alpha_loss)(ts.log_alpha, logp, self.target_entropy)
        upd, alpha_opt = self.opt.update(jax.tree.map(lambda g: g * warm, gal), ts.alpha_opt, ts.log_alpha)
        target = optax.incremental_update(critic, ts.target, c.tau)
        ts = ts.replace(actor=actor, critic=critic, target=target, log_alpha=optax.apply_updates(ts.log_alpha, upd),
                        actor_opt=actor_opt, critic_opt=critic_opt, alpha_opt=alpha_opt, rng=rng,
                        updates=ts.updates + 1)
        return ts, {"critic_loss": lc, "actor_loss": la, "alpha": alpha, "q": info["q"]}

    def iteration(self, ts: TrainState) -> tuple[TrainState, dict]:
        """One compiled training iteration: step every env once, insert, then the gradient updates."""
        ts, env_info = self._env_step(ts)
        ready = ts.replay.size >= self.c.batch_size

        def do_updates(ts):
            return jax.lax.scan(lambda t, _: self._update(t), ts, None, length=self.c.updates_per_iteration)

        def skip(ts):
            zero = {"critic_loss": 0.0, "actor_loss": 0.0, "alpha": jnp.exp(ts.log_alpha), "q": 0.0}
            return ts, jax.tree.map(lambda v: jnp.zeros(self.c.updates_per_iteration) + v, zero)

        ts, upd_info = jax.lax.cond(ready, do_updates, skip, ts)
        return ts, {**env_info, **jax.tree.map(jnp.mean, upd_info)}

    def epoch(self, ts: TrainState) -> tuple[TrainState, dict]:
        ts, infos = jax.lax.scan(lambda t, _: self.iteration(t), ts, None, length=self.c.iterations_per_epoch)
        return ts, {"reward": infos["reward"].mean(), "episodes": infos["episodes"].sum(),
                    "successes": infos["successes"].sum(), "critic_loss": infos["critic_loss"][-1],
                    "actor_loss": infos["actor_loss"][-1], "alpha": infos["alpha"][-1]}

    def residual_policy(self, ts: TrainState) -> Callable:
        """Deterministic combined controller for evaluation: (obs_dict, a0) -> a0 + B tanh(mean)."""
        actor, norm, c = ts.actor, ts.normalizer, self.c

        def policy(obs, a0, rng):
            del rng
            mean, _ = self.actor.apply(actor, norm(features(obs, a0, c.sim_only_features)))
            return residual_action(a0, deterministic(mean), c.residual)

        return policy


def train(env, base_policy: Callable, config: SACConfig = SACConfig(),
          progress_fn: Callable[[int, dict], None] | None = None) -> tuple[ResidualSAC, TrainState]:
    """Run config.epochs compiled epochs; progress_fn(env_steps, metrics) after each."""
    sac = ResidualSAC(env, base_policy, config)
    ts = jax.jit(sac.init)(jax.random.PRNGKey(config.seed))
    epoch = jax.jit(sac.epoch)
    for _ in range(config.epochs):
        ts, info = epoch(ts)
        if progress_fn is not None:
            progress_fn(int(ts.env_steps), jax.tree.map(float, info))
    return sac, ts
