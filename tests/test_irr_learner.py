"""The IRR reward and image features plug into the learner on the real rendering env, and such a policy
(no privileged features) exports and runs in the NumPy runtime with the same z."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.agents.export import export_residual
from irr_jax.agents.rewards import irr_reward
from irr_jax.agents.sac import ResidualSAC, SACConfig
from irr_jax.encoders import EmbeddingSpec
from irr_jax.envs import make
from irr_jax.policies import imperfect_policy
from irr_jax.runtime import ResidualController

D = 16


def _embed(img: jax.Array) -> jax.Array:
    """A stand-in encoder (mean colour + a coarse grid), eq. 1 normalized: [H, W, 3] uint8 -> [16]."""
    x = img.astype(jnp.float32)
    z = jnp.concatenate([x.reshape(-1, 3).mean(0), x[::4, ::4].reshape(-1)[: D - 3]])
    return z / jnp.linalg.norm(z)


def test_irr_reward_and_image_features_through_learner_and_export(tmp_path):
    # 1 s attempts: the deadline ends each episode after 5 control steps, then the 3-frame window
    env = make("cube_to_container", render=True, render_size=16, render_shadows=False, episode_time=1.0)
    bank = jax.vmap(_embed)(jax.random.randint(jax.random.PRNGKey(0), (8, 16, 16, 3), 0, 255).astype(jnp.uint8))
    cfg = SACConfig(num_envs=2, iterations_per_epoch=20, batch_size=2, buffer_capacity=2 * 24, hidden=(8,),
                    sim_only_features=False)
    sac = ResidualSAC(env, imperfect_policy, cfg, reward=irr_reward(_embed, bank, k=2, tau=0.5), embed=_embed)
    init, epoch = sac.compiled()
    ts, _ = epoch(init(jax.random.PRNGKey(0)))
    assert ts.normalizer.mean.shape == (D + 20 + 4 + 7,)
    d = jax.tree.map(np.asarray, ts.replay.data)
    done = d["done"][:20] > 0
    assert done.sum() >= 2  # every env finished an episode
    r_end, r_mid = d["reward"][:20][done], d["reward"][:20][~done]
    assert np.all(r_mid == 0.0) and np.all((r_end > 0.0) & (r_end <= 1.0))  # timeouts are not aborts: q_T = 1
    # the window's frames are held still by the env: those transitions are flagged as interventions
    assert np.all(d["intervention"][:20][done]) and not np.all(d["intervention"][:20])

    # give the zero-initialised output layer weights so the parity below is not a0 == a0
    ts = ts.replace(actor=jax.tree.map(lambda v: v + 0.3 * jax.random.normal(jax.random.PRNGKey(1), v.shape),
                                       ts.actor))
    spec = EmbeddingSpec("stand_in", "0" * 8, "mean", "none", 16, 1e-6, D)
    ctrl = ResidualController.load(export_residual(sac, ts, tmp_path / "exp", encoder_spec=spec))
    state = jax.tree.map(lambda v: v[0], ts.env_state)
    obs = {**env.policy_obs(state), "image": state.obs["image"]}
    a0 = jnp.array([0.004, -0.002, 0.001, 0.0, 0.01, 0.0, -1.0])
    ref = np.asarray(sac.residual_policy(ts)(obs, a0, None))
    z = np.asarray(_embed(obs["image"]))
    keys = ("encoder", "weights_hash", "pooling", "preprocessing")
    _, info = ctrl(z, np.asarray(obs["proprio"]), np.asarray(obs["task"]), np.asarray(a0), stamp=0.0,
                   encoder={k: getattr(spec, k) for k in keys})
    assert info["used_residual"] and np.abs(ref - np.asarray(a0)).max() > 1e-3
    np.testing.assert_allclose(info["a_cmd"], ref, atol=1e-5)
