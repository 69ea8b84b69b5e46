"""The IRR reward and image features plug into the learner on the real rendering env (r_T recomputed from the
window's own frames), an image-conditioned residual is evaluated through the standard protocol call, and such a
policy (no privileged features) exports and runs in the NumPy runtime with the same z."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _tiny_visual import tiny_visual_policy

from irr_jax.agents.export import export_residual
from irr_jax.agents.residual import residual_action
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.agents.window_frames import default_chunk, window_frame_records
from irr_jax.encoders import EmbeddingSpec
from irr_jax.envs import TerminationCause, make
from irr_jax.envs.assets import load_eval_layouts
from irr_jax.evaluation import evaluate
from irr_jax.experiments.export_parity import closed_loop_inputs, runtime_differences
from irr_jax.policies import imperfect_policy
from irr_jax.rewards import terminal_reward
from irr_jax.rewards.terminal import irr_reward
from irr_jax.runtime import ResidualController

D = 16


def _embed(img: jax.Array) -> jax.Array:
    """A stand-in encoder (mean colour + a coarse grid), eq. 1 normalized: [H, W, 3] uint8 -> [16]."""
    x = img.astype(jnp.float32)
    z = jnp.concatenate([x.reshape(-1, 3).mean(0), x[::4, ::4].reshape(-1)[: D - 3]])
    return z / jnp.linalg.norm(z)


def _np_irr(window_z: np.ndarray, bank: np.ndarray, k: int, tau: float) -> float:
    """Eq. 3-5 in float64 NumPy: min over the window of exp(-mean of the k smallest squared distances / tau)."""
    d = ((window_z[:, None, :] - bank[None]) ** 2).sum(-1)
    return float(np.exp(-np.sort(d, axis=-1)[:, :k].mean(-1) / tau).min())


def test_irr_reward_and_image_features_over_a_visual_base_through_learner_and_export(tmp_path):
    """The learner over a visual pi_0 (`irr-jax train --base visual`): the base sees the rendered image each step,
    the IRR reward's window frames are those same images, the image-featured residual exports."""
    base = tiny_visual_policy(5, action_std=0.003)  # random weights: what it does is irrelevant here
    # 1 s attempts: the deadline ends each episode after 5 control steps, then the 3-frame window
    env = make("cube_to_container", **base.env_overrides, render_shadows=False, episode_time=1.0)
    size = env.config.render_size
    bank = jax.vmap(_embed)(jax.random.randint(jax.random.PRNGKey(0), (8, size, size, 3), 0, 255).astype(jnp.uint8))
    k, tau = 2, 0.5
    cfg = SACConfig(num_envs=2, iterations_per_epoch=20, batch_size=2, buffer_capacity=2 * 24, hidden=(8,),
                    sim_only_features=False)
    sac = ResidualSAC(env, base, cfg, reward=irr_reward(_embed, bank, k=k, tau=tau), embed=_embed)
    init, epoch = sac.compiled()
    ts0 = init(jax.random.PRNGKey(0))
    ts, _ = epoch(ts0)
    # the same run twice is the same run: the MuJoCo C envs step on host threads inside the compiled epoch, and
    # the replay, the learner's weights and its optimizer state come out bit for bit the same
    again, _ = epoch(ts0)
    leaves, leaves_again = jax.tree.leaves(ts), jax.tree.leaves(again)
    assert len(leaves) == len(leaves_again) and all(
        np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(leaves, leaves_again, strict=True))
    assert ts.normalizer.mean.shape == (D + 20 + 4 + 7,)
    d = jax.tree.map(np.asarray, ts.replay.data)
    # the first command of each env is the visual base's own first action on its first rendered observation
    obs0 = {key: v for key, v in ts0.obs.items() if key != "z"}
    want_a0 = np.stack([np.asarray(base(jax.tree.map(lambda v, i=i: v[i], obs0), None))[0] for i in range(2)])
    np.testing.assert_allclose(d["a0"][0], want_a0, atol=1e-6)
    assert np.abs(want_a0[:, :6]).max() > 1e-5  # a command that moves: the comparison can fail
    done = d["done"][:20] > 0  # [slot, env]
    assert done.sum() >= 2  # every env finished an episode
    assert np.all(d["reward"][:20][~done] == 0.0)
    # the window's frames are held still by the env: those transitions are flagged as interventions
    assert np.all(d["intervention"][:20][done]) and not np.all(d["intervention"][:20])

    # r_T recomputed independently: replay the stored commands S(a0 + B delta) from the initial states, embed each
    # window frame's image, and evaluate eq. 5 in float64 (and with terminal_reward) on those embeddings.
    first = done.argmax(0)  # each env's first episode end (slot)
    step = jax.jit(lambda s, a: (s2 := jax.vmap(env.step)(s, a), jax.vmap(env.policy_obs)(s2)))
    s, window = ts0.env_state, [[] for _ in range(cfg.num_envs)]
    for t in range(int(first.max()) + 1):
        s, replay_obs = step(s, residual_action(jnp.asarray(d["a0"][t]), jnp.asarray(d["delta"][t]), cfg.residual))
        for i in range(cfg.num_envs):
            if t <= first[i] and float(s.info["window_frame"][i]) > 0:
                window[i].append(np.asarray(_embed(s.obs["image"][i]), np.float64))
    bank64 = np.asarray(bank, np.float64)
    for i in range(cfg.num_envs):
        assert int(d["cause"][first[i], i]) == TerminationCause.TIMEOUT  # a timeout is not an abort: q_T = 1
        wz = np.stack(window[i])
        assert wz.shape == (env.config.window_steps, D)
        ref = _np_irr(wz, bank64, k, tau)
        assert 0.01 < ref < 0.99  # a value that tells a wrong window or bank apart
        got = float(d["reward"][first[i], i])
        np.testing.assert_allclose(got, ref, rtol=1e-4)
        via_eq = terminal_reward(jnp.asarray(wz, jnp.float32), jnp.ones(len(wz), bool), bank, k, tau)
        np.testing.assert_allclose(got, float(via_eq), rtol=1e-5)

    # give the zero-initialised output layer weights so the parity below is not a0 == a0
    ts = ts.replace(actor=jax.tree.map(lambda v: v + 0.3 * jax.random.normal(jax.random.PRNGKey(1), v.shape),
                                       ts.actor))
    # the image-conditioned combined controller runs through the same evaluation call as a privileged one (its
    # residual reads obs["image"], which the protocol's observations carry when the env renders)
    layouts = jnp.asarray(load_eval_layouts("cube_to_container")[:2])
    summary = evaluate(base, env=env, layouts=layouts, residual=sac.residual_apply,
                       residual_params=sac.policy_params(ts))
    assert summary["episodes"] == 2 and summary["controller"].startswith("combined")
    assert sum(summary["causes"].values()) == 2
    rerun = evaluate(base, env=env, layouts=layouts, residual=sac.residual_apply,
                     residual_params=sac.policy_params(ts))
    assert len(summary["outcomes"]) == 2 and rerun["outcomes"] == summary["outcomes"]
    assert rerun["causes"] == summary["causes"]

    spec = EmbeddingSpec("stand_in", "0" * 8, "mean", "none", size, 1e-6, D)
    ctrl = ResidualController.load(export_residual(sac, ts, tmp_path / "exp", encoder_spec=spec, onnx=False))
    obs = jax.tree.map(lambda v: v[0], replay_obs)  # env 0's observation at the replay's last step
    a0 = jnp.array([0.004, -0.002, 0.001, 0.0, 0.01, 0.0, -1.0])
    ref = np.asarray(sac.residual_policy(ts)(obs, a0, None))
    z = np.asarray(_embed(obs["image"]))
    keys = ("encoder", "weights_hash", "pooling", "preprocessing")
    _, info = ctrl(z, np.asarray(obs["proprio"]), np.asarray(obs["task"]), np.asarray(a0), stamp=0.0,
                   encoder={k: getattr(spec, k) for k in keys})
    assert info["used_residual"] and np.abs(ref - np.asarray(a0)).max() > 1e-3
    np.testing.assert_allclose(info["a_cmd"], ref, atol=1e-5)
    # `irr-jax export-parity`: the runtime against the JAX controller over a closed loop of both envs
    rows = closed_loop_inputs(sac, sac.policy_params(ts), base, env, layouts, 3, jax.random.PRNGKey(5))
    runtimes = [ResidualController.load(tmp_path / "exp") for _ in range(2)]
    worst, refused, moved = runtime_differences(rows, runtimes, dataclasses.asdict(spec), env.config)
    assert not refused and moved > 1e-3 and worst <= 1e-5
    assert not np.array_equal(rows[0]["proprio"], rows[-1]["proprio"])  # the loop moved the arm


def test_window_frames_rendered_on_demand_match_every_step_rendering():
    """camera=True renders only the envs on a window frame (gathered to the front, a chunk of rows per loop
    iteration: 1 of 16 by default, 3 with a ragged last chunk, all 16 at once); their records equal those of the
    same states rendered into every observation."""
    kw = dict(render_size=16, render_shadows=False, episode_time=1.0)
    env_all, env_cam = make("cube_to_container", render=True, **kw), make("cube_to_container", camera=True, **kw)
    n = 16
    bank = jax.vmap(_embed)(jax.random.randint(jax.random.PRNGKey(0), (8, 16, 16, 3), 0, 255).astype(jnp.uint8))
    reward = irr_reward(_embed, bank, k=2, tau=0.5)
    cfg = SACConfig(num_envs=n, batch_size=n, buffer_capacity=4 * n, hidden=(8,))
    sac = ResidualSAC(env_cam, imperfect_policy, cfg, reward=reward)
    keys = jax.random.split(jax.random.PRNGKey(3), n)
    want = np.asarray(jax.jit(lambda k: jax.vmap(reward.frame)(jax.vmap(env_all.policy_obs)(
        jax.vmap(env_all.reset)(k))))(keys))
    s_cam, obs_cam = jax.jit(lambda k: (s := jax.vmap(env_cam.reset)(k), jax.vmap(env_cam.policy_obs)(s)))(keys)
    assert "image" not in obs_cam
    assert default_chunk(n) == 1 and default_chunk(64) == 2 and default_chunk(1024) == 32
    ladder = {None: jax.jit(sac._frame_records)}  # the learner's own call: the default chunk
    for k in (3, n):
        ladder[k] = jax.jit(lambda s, o, fr, k=k: window_frame_records(reward.frame, env_cam, s, o, fr, True, k))
    for on in ([], [5], [2, 11], [0, 3, 9], [1, 4, 6, 7, 12, 15], list(range(n))):
        frame = np.isin(np.arange(n), on)
        for k, records in ladder.items():
            got = np.asarray(records(s_cam, obs_cam, jnp.asarray(frame)))
            np.testing.assert_allclose(got[frame], want[frame], atol=1e-6, err_msg=f"chunk {k}, frames {on}")
    with pytest.raises(ValueError, match="chunk must be in 1..16"):
        window_frame_records(reward.frame, env_cam, s_cam, obs_cam, jnp.asarray(frame), True, 17)
    # a rendering env (a visual base's): the observation's own image, gathered; the encoder runs on those rows only
    s_all, obs_all = jax.jit(lambda k: (s := jax.vmap(env_all.reset)(k), jax.vmap(env_all.policy_obs)(s)))(keys)
    gathered = jax.jit(lambda s, o, fr: window_frame_records(reward.frame, env_all, s, o, fr, True, 3))
    for on in ([], [2, 11], list(range(n))):
        frame = np.isin(np.arange(n), on)
        got = np.asarray(gathered(s_all, obs_all, jnp.asarray(frame)))
        np.testing.assert_allclose(got[frame], want[frame], atol=1e-6, err_msg=f"rendered obs, frames {on}")
        untouched = ~frame & (np.arange(n) != 0)  # env 0 pads a ragged chunk (its own record)
        assert np.all(got[untouched] == 0.0), f"records computed for envs off a window frame ({on})"
    ts = jax.eval_shape(sac.init, jax.random.PRNGKey(0))  # shapes only: no compile of the learner's init
    assert ts.window.shape == (n, env_cam.config.window_steps, D)
    with pytest.raises(ValueError, match="camera=True"):
        ResidualSAC(make("cube_to_container", **kw), imperfect_policy, cfg, reward=reward)


def test_initial_residual_is_exactly_the_base():
    """`irr-jax train` evaluates the base alone as the combined controller with the initial (zero) residual, so base
    and residual evaluations share one compiled rollout (which only ever replaces a0 by residual(params, obs, a0)):
    on any observation, the initial residual's command must be a0 itself, bit for bit."""
    env = make("cube_to_container")
    sac = ResidualSAC(env, imperfect_policy, SACConfig(num_envs=2, batch_size=2, buffer_capacity=8, hidden=(8,)))
    ts = jax.jit(sac.init)(jax.random.PRNGKey(3))
    zero = sac.policy_params(ts)
    k = jax.random.split(jax.random.PRNGKey(4), 4)
    n = 256
    obs = {"proprio": jax.random.normal(k[0], (n, 20)), "task": jax.nn.one_hot(jnp.zeros(n, int), 4),
           "privileged": jax.random.normal(k[1], (n, 17)), "time": jax.random.uniform(k[2], (n, 1))}
    a0 = jax.random.normal(k[3], (n, 7)) * 0.01
    got = jax.jit(jax.vmap(sac.residual_apply, in_axes=(None, 0, 0, None)))(zero, obs, a0, None)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(a0))
    # the same call with trained-looking weights does move the command: the comparison can fail
    moved = sac.policy_params(ts.replace(actor=jax.tree.map(lambda v: v + 0.1, ts.actor)))
    assert np.abs(np.asarray(jax.vmap(sac.residual_apply, in_axes=(None, 0, 0, None))(moved, obs, a0, None))
                  - np.asarray(a0)).max() > 1e-4


def test_z_t_and_a_visual_base_share_one_encoder_pass():
    """`--features image` over a visual base whose encoder is phi: the base's query and z_t come from one encoder
    pass (`VisualPolicy.chunk_and_embedding`), equal to the base's chunk and phi's own embedding computed apart;
    the traced query holds one patch-embedding convolution instead of two. `shared_encoder_pass` (what `irr-jax
    train` uses) shares only where phi's spec equals the base's (the same weights) and the pooling reads patch
    features."""
    from _tiny_visual import tiny_visual_policy

    from irr_jax.policies.base_choice import BaseChoice, shared_encoder_pass

    policy = tiny_visual_policy(5, action_std=0.003)
    env = make("cube_to_container", **policy.env_overrides, render_shadows=False, episode_time=1.0)
    pooling = "grid2x2"
    choice = BaseChoice("visual", policy, policy.env_overrides, {"kind": "visual"})
    shared_fn = shared_encoder_pass(choice, policy, pooling)
    assert shared_fn is not None
    assert shared_encoder_pass(choice, tiny_visual_policy(6), pooling) is None  # another phi: its own pass
    assert shared_encoder_pass(choice, policy, "cls") is None
    embed = lambda img: policy.embed(img[None], pooling)[0]  # noqa: E731
    cfg = SACConfig(num_envs=2, batch_size=2, buffer_capacity=8, hidden=(8,), sim_only_features=False)
    shared = ResidualSAC(env, policy, cfg, embed=embed, base_with_embedding=shared_fn)
    apart = ResidualSAC(env, policy, cfg, embed=embed)
    with pytest.raises(ValueError, match="give embed too"):
        ResidualSAC(env, policy, cfg, base_with_embedding=shared_fn)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 2))
    key = jax.random.PRNGKey(1)
    queries = {name: (lambda s, k, sac=sac: sac._query_observed(sac._observe(s), k))
               for name, sac in (("shared", shared), ("apart", apart))}
    (c1, o1), (c2, o2) = (jax.jit(q)(states, key) for q in queries.values())
    assert o1["z"].shape == (2, policy.embedding_spec(pooling).dim)
    np.testing.assert_allclose(np.asarray(o1["z"]), np.asarray(o2["z"]), atol=1e-5)
    np.testing.assert_allclose(np.asarray(c1), np.asarray(c2), atol=1e-5)
    assert np.abs(np.asarray(o1["z"][0] - o1["z"][1])).max() > 1e-4  # two layouts, two embeddings: not vacuous
    convs = {name: str(jax.make_jaxpr(q)(states, key)).count("conv_general_dilated") for name, q in queries.items()}
    assert convs == {"shared": 1, "apart": 2}
