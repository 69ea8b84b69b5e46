"""Residual SAC on a batched env: one compiled training iteration (step every env, insert, update), scanned.

    sac, ts = train(env, base_policy, SACConfig(num_envs=256), progress_fn=print)
    sac, ts = train(env, base_policy, SACConfig(num_envs=4096, devices=0), reward=irr_reward(...))  # all GPUs

The base policy pi_0 predicts chunks (OFT: `horizon` actions, `execute` of them run before the next query);
at every control step the actor picks delta ~ pi_theta(. | features) and the env runs S(a0 + B delta) (eq. 7).
Features: [privileged (sim-only stand-in for z_t) | proprio p_t | task one-hot g | a0], normalized by running
statistics that are part of the training state. Replay stores the sampled delta (never the clipped command),
the executed action, a0, whether S clipped, whether the env intervened (automatic retreat or window hold: the
command was not executed), the env time stamp, the termination cause, the reward and the terminal flag
(time-limit truncations, info["truncation"], bootstrap). Python only loops over epochs.
Rewards: the env's own (oracle) reward, or a pluggable `TerminalReward` of the terminal observation window
(`irr_jax.rewards.terminal`: oracle, geometric, IRR), kept per env while the window's frames arrive.
`SACConfig` (its checks and its reading back from a checkpoint's JSON) is `irr_jax.agents.sac_config`.
With `embed` given and sim_only_features=False, z_t = embed(image) [d] leads the features (the env renders); with
`base_with_embedding` as well (a visual base whose encoder is phi), the base's query and z_t share one encoder pass.
Only the envs whose episode ended are reset (and rendered), a few rows at a time (`irr_jax.agents.row_gather`).
Targets use n-step returns (`n_step`); `devices` > 1 shards envs and batches (`irr_jax.agents.sharding`).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from irr_jax.agents.losses import actor_loss, alpha_loss, critic_loss
from irr_jax.agents.networks import Actor, DoubleCritic, deterministic, tanh_gaussian_sample
from irr_jax.agents.observation_features import Normalizer, features
from irr_jax.agents.replay import ReplayState, replay_init, replay_insert, replay_ready, replay_sample
from irr_jax.agents.residual import residual_action
from irr_jax.agents.row_gather import replace_rows
from irr_jax.agents.sac_config import SACConfig, check_config
from irr_jax.agents.sharding import constrain, data_mesh, state_shardings
from irr_jax.agents.window_frames import window_frame_records
from irr_jax.envs.termination import Phase
from irr_jax.rewards.knn import success_decision
from irr_jax.rewards.terminal import TerminalReward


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
    obs: dict  # per env, the current state's observation (policy_obs, + image / z): observed once per step
    chunk: jax.Array  # [N, H, 7] current base-policy chunk
    chunk_index: jax.Array  # [N] int32: the chunk's action for the current step (always < execute)
    window: object  # [N, m, ...] records of the reward's frame function for the window frames so far
    window_count: jax.Array  # [N] int32: window frames recorded this episode
    rng: jax.Array
    env_steps: jax.Array
    updates: jax.Array


class ResidualSAC:
    """Holds the static pieces (env, base policy, networks, optimizers) of one training run."""

    def __init__(self, env, base_policy: Callable, config: SACConfig, reward: TerminalReward | None = None,
                 embed: Callable[[jax.Array], jax.Array] | None = None,
                 base_with_embedding: Callable | None = None):
        """embed: image [H, W, 3] -> z_t [d] (residual features from the camera: exportable). base_with_embedding:
        (obs, rng) -> (chunk, z_t) for one env, the base policy and `embed` from one encoder pass (a visual base
        whose encoder is phi: `VisualPolicy.chunk_and_embedding`); it must agree with base_policy and embed, which
        still serve the terminal states and evaluation."""
        c = check_config(config)
        env_cfg = getattr(env, "config", None)
        renders = getattr(env_cfg, "render", False)
        if embed is not None and not renders:
            raise ValueError("the embedding z_t needs camera images: build the env with render=True")
        if reward is not None and reward.needs_image and not (renders or getattr(env_cfg, "camera", False)):
            raise ValueError("the reward needs camera images: build the env with render=True (every step) or "
                             "camera=True (the window frames alone)")
        if embed is not None and c.sim_only_features:
            raise ValueError("embed is given but sim_only_features=True: z_t would be ignored")
        if base_with_embedding is not None and embed is None:
            raise ValueError("base_with_embedding shares the base's encoder pass with z_t: give embed too (the "
                             "terminal states and evaluation embed on their own)")
        self.mesh = data_mesh(c.devices) if c.devices != 1 else None
        d = 1 if self.mesh is None else self.mesh.size
        if c.num_envs % d or c.batch_size % d:
            raise ValueError(f"num_envs {c.num_envs} and batch_size {c.batch_size} must divide by {d} devices")
        self.env, self.base, self.c, self.reward, self.embed = env, base_policy, config, reward, embed
        self.base_with_embedding = base_with_embedding
        self.window_steps = int(getattr(getattr(env, "config", None), "window_steps", 1))
        self.actor = Actor(6, config.hidden, config.layer_norm, config.init_log_std)
        self.critic = DoubleCritic(config.hidden, config.layer_norm)
        self.opt = optax.adam(config.learning_rate)
        self.target_entropy = -6.0

    # --- pieces --------------------------------------------------------------------------------------
    def _sample(self, params, x, rng):
        mean, log_std = self.actor.apply(params, x)
        return tanh_gaussian_sample(mean, log_std, rng)

    def _q(self, params, x, a):
        return self.critic.apply(params, x, a)

    def _observe(self, env_state, embed: bool = True) -> dict:
        """Per env: policy_obs (+ image when rendering, + z when embedding and `embed`, unless the base's query
        computes z in its own encoder pass: `_query_observed`)."""
        obs = jax.vmap(self.env.policy_obs)(env_state)  # carries "image" when the env renders
        if embed and self.embed is not None and self.base_with_embedding is None:
            obs["z"] = jax.vmap(self.embed)(obs["image"])
        return obs

    def _query_observed(self, obs: dict, rng) -> tuple[jax.Array, dict]:
        """The base's chunks [N, H, 7] for the observations, and the observations with z: from the base's own
        encoder pass with `base_with_embedding`, else as `_observe` made them."""
        if self.base_with_embedding is None:
            return self._query(obs, rng), obs
        chunk, z = self._query(obs, rng, self.base_with_embedding)
        return chunk, {**obs, "z": z}

    def _query(self, obs: dict, rng, base: Callable | None = None):
        """`base` (default: the base policy) on each env's observation, which z is not part of: chunks [N, H, 7]."""
        base_obs = {k: v for k, v in obs.items() if k != "z"}
        return jax.vmap(self.base if base is None else base)(base_obs, jax.random.split(rng, obs["proprio"].shape[0]))

    def _frame_records(self, stepped, obs: dict, frame: jax.Array):
        """The reward's frame records [N, ...] of the envs on a window frame (`window_frame_records`)."""
        return window_frame_records(self.reward.frame, self.env, stepped, obs, frame, self.reward.needs_image)

    def _record(self, stepped, obs: dict, frame: jax.Array, window, count):
        """Write the reward's frame records of the envs whose new state is a window frame."""
        rec = self._frame_records(stepped, obs, frame)
        m = self.window_steps
        slot = jax.nn.one_hot(jnp.minimum(count, m - 1), m, dtype=bool) & frame[:, None]  # [N, m]
        put = lambda w, r: jnp.where(slot.reshape(slot.shape + (1,) * (r.ndim - 1)), r[:, None], w)
        return jax.tree.map(put, window, rec), count + frame.astype(jnp.int32)

    def _window_init(self, obs: dict):
        if self.reward is None:
            return jnp.zeros((self.c.num_envs, 0)), jnp.zeros(self.c.num_envs, jnp.int32)
        if self.reward.needs_image and "image" not in obs:  # on-demand camera: the image the window will have
            size = self.env.config.render_size
            obs = {**obs, "image": jax.ShapeDtypeStruct((self.c.num_envs, size, size, 3), jnp.uint8)}
        shape = jax.eval_shape(jax.vmap(self.reward.frame), obs)
        window = jax.tree.map(lambda s: jnp.zeros((s.shape[0], self.window_steps) + s.shape[1:], s.dtype), shape)
        return window, jnp.zeros(self.c.num_envs, jnp.int32)

    def init(self, rng: jax.Array) -> TrainState:
        c = self.c
        k_env, k_a, k_c, k_q, k_run = jax.random.split(rng, 5)
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, c.num_envs))
        chunk, obs = self._query_observed(self._observe(env_state), k_q)
        x = features(obs, chunk[:, 0], c.sim_only_features, c.time_feature)
        actor = self.actor.init(k_a, x)
        critic = self.critic.init(k_c, x, jnp.zeros((c.num_envs, 6)))
        log_alpha = jnp.log(jnp.float32(c.init_alpha))
        example = {"obs": x[0], "next_obs": x[0], "delta": jnp.zeros(6), "a0": jnp.zeros(7), "a_exec": jnp.zeros(7),
                   "clipped": jnp.bool_(False), "intervention": jnp.bool_(False), "reward": jnp.float32(0),
                   "terminal": jnp.float32(0), "truncated": jnp.float32(0), "done": jnp.float32(0),
                   "cause": jnp.int32(0), "stamp": jnp.float32(0)}
        norm = Normalizer(jnp.zeros(x.shape[-1]), jnp.ones(x.shape[-1]), jnp.float32(1e-4))
        bf16 = ("obs", "next_obs") if c.bf16_features else ()
        replay = replay_init(example, c.buffer_capacity, width=c.num_envs, bf16_fields=bf16)
        window, count = self._window_init(obs)
        return TrainState(actor, critic, critic, log_alpha, self.opt.init(actor), self.opt.init(critic),
                          self.opt.init(log_alpha), norm, replay, env_state, obs, chunk,
                          jnp.zeros(c.num_envs, jnp.int32), window, count, k_run, jnp.int32(0), jnp.int32(0))

    def _env_step(self, ts: TrainState) -> tuple[TrainState, dict]:
        """Act, step, reset the finished envs, then observe and query the base once on the new states.

        The next state's features x' (replay's next_obs) are those the controller acts on at the next step, so
        the base policy and the embedding run once per env step. For an env whose episode ended, x' is of its
        terminal state (`_terminal_features`).
        """
        c = self.c
        n = c.num_envs
        rng, k_act, k_reset, k_q, k_qt = jax.random.split(ts.rng, 5)
        rows = jnp.arange(n)
        a0 = ts.chunk[rows, ts.chunk_index]
        x = features(ts.obs, a0, c.sim_only_features, c.time_feature)
        delta, _ = self._sample(ts.actor, ts.normalizer(x), k_act)
        stepped = jax.vmap(self.env.step)(ts.env_state, residual_action(a0, delta, c.residual))
        done = stepped.done > 0
        truncated = stepped.info.get("truncation", jnp.zeros_like(stepped.done))

        # the finished envs' fresh episodes, reset (and, when the env renders, rendered) for those envs alone; env i
        # gets split(k_reset, N)[i] whichever others finish with it
        env_state = replace_rows(jax.vmap(self.env.reset), done, jax.random.split(k_reset, n), stepped,
                                 c.reset_chunk or None)
        env_state = constrain(env_state, self.mesh, P("data"))
        fresh, obs = self._query_observed(self._observe(env_state), k_q)
        nxt = ts.chunk_index + 1
        requery = done | (nxt >= c.execute)  # a fresh chunk every `execute` steps and on a reset
        chunk = jnp.where(requery[:, None, None], fresh, ts.chunk)
        index = jnp.where(requery, 0, nxt)
        x_live = features(obs, chunk[rows, index], c.sim_only_features, c.time_feature)

        stepped_obs = self._observe(stepped, embed=False)  # the stepped state's own observation (before resets)
        x_end = self._terminal_features(stepped_obs, done, truncated > 0, ts.chunk, nxt, k_qt)
        x_next = jnp.where(done[:, None], x_end, x_live)
        cs = stepped.pipeline_state
        window, count = ts.window, ts.window_count
        reward = stepped.reward
        if self.reward is not None:  # r_T of the terminal window replaces the env's reward
            frame = stepped.info.get("window_frame", stepped.done) > 0
            window, count = self._record(stepped, stepped_obs, frame, window, count)
            valid = jnp.arange(self.window_steps)[None] < count[:, None]
            r_t = jax.vmap(self.reward.window)(window, valid, cs.cause)
            reward = jnp.where(done, r_t, 0.0)
            count = jnp.where(done, 0, count)
        # the env overrode the command (automatic retreat, or holding still through the window): delta had no effect
        phase = getattr(ts.env_state.pipeline_state, "phase", None)
        intervention = jnp.zeros(n, bool) if phase is None else phase != Phase.ACTING
        tr = {"obs": x, "next_obs": x_next, "delta": delta, "a0": a0, "a_exec": cs.a_exec, "clipped": cs.clipped,
              "intervention": intervention,
              "reward": reward, "terminal": stepped.done * (1 - truncated), "truncated": truncated,
              "done": stepped.done, "cause": cs.cause, "stamp": cs.step.astype(jnp.float32) * self.env.config.ctrl_dt}
        ts = ts.replace(env_state=env_state, obs=obs, chunk=chunk, chunk_index=index, window=window,
                        window_count=count, rng=rng, replay=replay_insert(ts.replay, tr),
                        normalizer=ts.normalizer.update(x), env_steps=ts.env_steps + n)
        success = done & (cs.cause == 1)
        info = {"reward": reward.mean(), "episodes": stepped.done.sum(), "successes": success.sum().astype(jnp.float32),
                "terminal_reward_sum": jnp.where(done, reward, 0.0).sum()}
        if self.reward is not None and self.reward.eta is not None:  # eq. 6's y-hat against verified success (a
            accepted = done & (success_decision(reward, self.reward.eta) > 0)  # log only: verified success
            #                                                                    never enters an update)
            info.update(accepted=accepted.sum().astype(jnp.float32),
                        accepted_successes=(accepted & success).sum().astype(jnp.float32))
        return ts, info

    def _terminal_features(self, stepped_obs: dict, done, truncated, chunk, nxt, rng) -> jax.Array:
        """x' [N, F] of the terminal states from their observation without z (rows of envs that did not finish
        are not used).

        Proprio, task, clock and privileged parts are the terminal state's. z: embedded for the finished envs
        only (gathered, at most N/16 per step; all envs in the rare step with more). a0': the current chunk's
        continuation (the base's own prediction of its next action), or, where the chunk is spent, a real base
        query at the terminal state, which runs only in steps where an env was truncated: terminal transitions
        do not bootstrap, so their a0' never enters a target and a base forward pass for it would be wasted.
        """
        c, n = self.c, done.shape[0]
        obs = dict(stepped_obs)
        if self.embed is not None:
            k = max(1, n // 16)

            def few(_):
                idx = jnp.nonzero(done, size=k, fill_value=0)[0]
                z = jax.vmap(self.embed)(obs["image"][idx])
                zero = jax.eval_shape(self.embed, obs["image"][0])
                return jnp.zeros((n,) + zero.shape, zero.dtype).at[idx].set(z)

            obs["z"] = jax.lax.cond(jnp.sum(done) > k, lambda _: jax.vmap(self.embed)(obs["image"]), few, None)
        rows = jnp.arange(n)
        cont = chunk[rows, jnp.minimum(nxt, chunk.shape[1] - 1)]
        spent = (nxt >= c.execute)[:, None]
        a0 = jax.lax.cond(jnp.any(done & truncated), lambda _: jnp.where(spent, self._query(obs, rng)[:, 0], cont),
                          lambda _: cont, None)
        return features(obs, a0, c.sim_only_features, c.time_feature)

    def _update(self, ts: TrainState) -> tuple[TrainState, dict]:
        c = self.c
        rng, k_s, k_c, k_a = jax.random.split(ts.rng, 4)
        b = constrain(replay_sample(ts.replay, k_s, c.batch_size, c.n_step, c.gamma), self.mesh, P("data"))
        batch = {"obs": ts.normalizer(b["obs"]), "next_obs": ts.normalizer(b["next_obs"]), "action": b["delta"],
                 "reward": b["reward"], "terminal": b["terminal"], "discount": b["discount"]}
        alpha = jnp.exp(ts.log_alpha)
        (lc, info), gc = jax.value_and_grad(critic_loss, has_aux=True)(
            ts.critic, ts.target, ts.actor, alpha, batch, k_c, self._q, self._sample, c.gamma)
        upd, critic_opt = self.opt.update(gc, ts.critic_opt, ts.critic)
        critic = optax.apply_updates(ts.critic, upd)
        (la, logp), ga = jax.value_and_grad(actor_loss, has_aux=True)(
            ts.actor, critic, alpha, batch["obs"], k_a, self._q, self._sample, c.residual_l2)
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
        ready = replay_ready(ts.replay, self.c.batch_size, self.c.n_step)

        def do_updates(ts):
            return jax.lax.scan(lambda t, _: self._update(t), ts, None, length=self.c.updates_per_iteration)

        def skip(ts):
            zero = {"critic_loss": 0.0, "actor_loss": 0.0, "alpha": jnp.exp(ts.log_alpha), "q": 0.0}
            return ts, jax.tree.map(lambda v: jnp.zeros(self.c.updates_per_iteration) + v, zero)

        ts, upd_info = jax.lax.cond(ready, do_updates, skip, ts)
        return ts, {**env_info, **jax.tree.map(jnp.mean, upd_info)}

    def epoch(self, ts: TrainState) -> tuple[TrainState, dict]:
        ts, infos = jax.lax.scan(lambda t, _: self.iteration(t), ts, None, length=self.c.iterations_per_epoch)
        sums = {k: infos[k].sum() for k in ("episodes", "successes", "terminal_reward_sum", "accepted",
                                            "accepted_successes") if k in infos}
        return ts, {"reward": infos["reward"].mean(), **sums, "critic_loss": infos["critic_loss"][-1],
                    "actor_loss": infos["actor_loss"][-1], "alpha": infos["alpha"][-1]}

    def residual_apply(self, params, obs: dict, a0: jax.Array, rng) -> jax.Array:
        """The deterministic combined controller as a function of params = `policy_params(ts)`: pass
        (sac.residual_apply, params) to `evaluate(..., residual=, residual_params=)` to compile it once."""
        return self.residual_policy_from(params["actor"], params["normalizer"])(obs, a0, rng)

    @staticmethod
    def policy_params(ts: TrainState) -> dict:
        return {"actor": ts.actor, "normalizer": ts.normalizer}

    def residual_policy(self, ts: TrainState) -> Callable:
        return self.residual_policy_from(ts.actor, ts.normalizer)

    def residual_policy_from(self, actor, norm) -> Callable:
        """Deterministic combined controller for evaluation: (obs_dict, a0) -> a0 + B tanh(mean)."""
        c = self.c

        def policy(obs, a0, rng):
            del rng
            if self.embed is not None and "z" not in obs:
                obs = {**obs, "z": self.embed(obs["image"])}
            mean, _ = self.actor.apply(actor, norm(features(obs, a0, c.sim_only_features, c.time_feature)))
            return residual_action(a0, deterministic(mean), c.residual)

        return policy

    def compiled(self) -> tuple[Callable, Callable]:
        """(init, epoch) jitted, with the data-parallel shardings when the run spans several devices."""
        if self.mesh is None:
            return jax.jit(self.init), jax.jit(self.epoch)
        shard = state_shardings(jax.eval_shape(self.init, jax.random.PRNGKey(0)), self.mesh)
        rep = NamedSharding(self.mesh, P())
        return (jax.jit(self.init, out_shardings=shard),
                jax.jit(self.epoch, in_shardings=(shard,), out_shardings=(shard, rep)))


def train(env, base_policy: Callable, config: SACConfig | None = None,
          progress_fn: Callable[[int, dict], None] | None = None, reward: TerminalReward | None = None,
          embed: Callable[[jax.Array], jax.Array] | None = None) -> tuple[ResidualSAC, TrainState]:
    """Run config.epochs compiled epochs (config None: `SACConfig()`); progress_fn(env_steps, metrics) after each."""
    config = SACConfig() if config is None else config
    sac = ResidualSAC(env, base_policy, config, reward=reward, embed=embed)
    init, epoch = sac.compiled()
    ts = init(jax.random.PRNGKey(config.seed))
    for _ in range(config.epochs):
        ts, info = epoch(ts)
        if progress_fn is not None:
            progress_fn(int(ts.env_steps), jax.tree.map(float, info))
    return sac, ts
