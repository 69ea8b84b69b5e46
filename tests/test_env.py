"""Env contract, controller tracking, constraint layer S, bad input, wrappers, registry."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_training

from irr_jax.envs import EnvConfig, TerminationCause, make, registered
from irr_jax.envs import kinematics as kin
from irr_jax.envs.constraints import execution_constraints
from irr_jax.envs.layouts import LAYOUT_SIZE, sample_layout
from irr_jax.envs.wrappers import wrap_for_training

OPEN = jnp.zeros(7).at[6].set(-1.0)


def test_reset_shapes_and_finite(env, env_reset, eval_layouts):
    s = env_reset(eval_layouts[0], jax.random.PRNGKey(0))
    assert s.obs.shape == (env.observation_size,) == (24,)
    assert env.action_size == 7
    assert s.info["privileged"].shape == (17,)
    assert np.all(np.isfinite(s.obs))
    np.testing.assert_allclose(s.obs[12:15], [0.40, 0.0, 0.35], atol=2e-3)  # home TCP
    np.testing.assert_allclose(s.info["privileged"][:2], eval_layouts[0][:2], atol=1e-6)  # cube where placed


def test_reset_same_seed_same_state(env):
    reset = jax.jit(env.reset)
    a, b = reset(jax.random.PRNGKey(3)), reset(jax.random.PRNGKey(3))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_controller_tracks_tcp_increment(env, env_step, env_reset, eval_layouts):
    s = env_reset(eval_layouts[0], jax.random.PRNGKey(0))
    p0 = np.asarray(s.obs[12:15])
    delta = np.array([0.02, -0.015, -0.025])
    s = env_step(s, OPEN.at[:3].set(jnp.asarray(delta)))
    assert float(s.metrics["clipped"]) == 0.0
    np.testing.assert_allclose(np.asarray(s.obs[12:15]) - p0, delta, atol=2e-3)
    for _ in range(3):  # the residual servo lag is taken up by the pose feedback
        s = env_step(s, OPEN)
    np.testing.assert_allclose(np.asarray(s.obs[12:15]) - p0, delta, atol=3e-4)


def test_controller_tracks_rotation(env, env_step, env_reset, eval_layouts):
    s = env_reset(eval_layouts[0], jax.random.PRNGKey(0))
    r0 = kin.quat_to_mat(s.obs[15:19])
    s = env_step(s, OPEN.at[5].set(0.1))
    for _ in range(2):
        s = env_step(s, OPEN)
    r1 = kin.quat_to_mat(s.obs[15:19])
    np.testing.assert_allclose(np.asarray(kin.so3_log(r1 @ r0.T)), [0, 0, 0.1], atol=3e-3)


def _S(action, config=None, tcp=(0.4, 0.0, 0.35), q=None):
    config = config or EnvConfig()
    q = jnp.asarray(config.home_qpos if q is None else q)
    eye = jnp.eye(3)
    jac = jnp.eye(6)
    tcp = jnp.asarray(tcp)
    return execution_constraints(jnp.asarray(action, jnp.float32), tcp, eye, tcp, eye, q, jac, config)


def test_S_passes_small_actions_unchanged():
    a = [0.01, -0.01, 0.005, 0.02, 0.0, -0.03, 1.0]
    a_exec, _, _, _, rep = _S(a)
    np.testing.assert_allclose(a_exec, a, atol=1e-6)
    assert not bool(rep.any)


def test_S_clips_per_step_bounds_and_reports():
    a_exec, _, _, _, rep = _S([0.2, 0.0, 0.0, 0.0, 0.0, 1.0, 3.0])
    c = EnvConfig().constraints
    np.testing.assert_allclose(np.asarray(a_exec)[[0, 5, 6]], [c.max_translation, c.max_rotation, 1.0], atol=1e-6)
    assert bool(rep.step_bound) and bool(rep.any)


def test_S_keeps_tcp_in_workspace():
    c = EnvConfig().constraints
    a_exec, _, pos, _, rep = _S([0.0, 0.0, -0.03, 0, 0, 0, 0], tcp=(0.4, 0.0, c.workspace_low[2] + 0.01))
    assert float(pos[2]) == pytest.approx(c.workspace_low[2])
    assert float(a_exec[2]) == pytest.approx(-0.01, abs=1e-6)
    assert bool(rep.workspace)


def test_S_joint_margin_and_speed():
    cfg = EnvConfig()
    q = list(cfg.home_qpos)
    q[0] = 2.96706 - cfg.constraints.joint_margin + 1e-3  # joint 1 just inside its margin
    _, q_t, _, _, rep = _S([0, 0, 0, 0, 0, 0, 0], cfg, q=q)
    assert float(q_t[0]) <= 2.96706 - cfg.constraints.joint_margin + 1e-6
    assert bool(rep.joint_margin)
    slow = dataclasses.replace(cfg, constraints=dataclasses.replace(cfg.constraints, speed_fraction=0.01))
    a_exec, _, _, _, rep = _S([0.03, 0, 0, 0, 0, 0, 0], slow)
    assert bool(rep.joint_speed) and float(a_exec[0]) < 0.03


def test_nan_action_ends_invalid(env, env_step, env_reset, eval_layouts):
    s = env_reset(eval_layouts[0], jax.random.PRNGKey(0))
    s = env_step(s, OPEN.at[0].set(jnp.nan))
    assert float(s.done) == 1.0
    assert int(s.pipeline_state.cause) == TerminationCause.INVALID
    assert np.all(np.isfinite(s.obs))


def test_bad_inputs_raise_clear_errors(env, eval_layouts):
    with pytest.raises(ValueError, match="unknown env"):
        make("stack_cubes")
    with pytest.raises(ValueError, match="not an integer multiple"):
        make("cube_to_container", ctrl_dt=0.2, sim_dt=0.003)
    with pytest.raises(ValueError, match="unknown EnvConfig field"):
        make("cube_to_container", ctrl_hz=5)
    with pytest.raises(ValueError, match="backend"):
        make("cube_to_container", backend="bullet")
    s = jax.eval_shape(env.reset_to_layout, eval_layouts[0])  # the checks run at trace time
    with pytest.raises(ValueError, match=r"action must have shape \(7,\)"):
        jax.eval_shape(env.step, s, jnp.zeros(6))
    with pytest.raises(ValueError, match="layout must have shape"):
        jax.eval_shape(env.reset_to_layout, jnp.zeros(3))
    assert set(registered()) >= {"cube_to_container", "cube_to_target_container", "cube_to_fixture"}


def test_layouts_respect_protocol():
    cfg = EnvConfig(task="cube_to_target_container")
    lay = np.asarray(jax.vmap(lambda k: sample_layout(k, cfg))(jax.random.split(jax.random.PRNGKey(0), 256)))
    assert lay.shape == (256, LAYOUT_SIZE)
    lc = cfg.layout
    for a, b, dmin in ((0, 3, lc.min_cube_container_distance), (0, 6, lc.min_cube_container_distance),
                       (3, 6, lc.min_container_distance)):
        assert np.all(np.linalg.norm(lay[:, a:a + 2] - lay[:, b:b + 2], axis=1) >= dmin - 1e-6)
    assert np.all(np.abs(lay[:, 2]) <= lc.cube_yaw_range + 1e-6)
    assert set(np.unique(lay[:, 9])) == {0.0, 1.0}


def test_brax_wrappers_run_unchanged(env):
    wrapped = brax_training.wrap(env, episode_length=5, action_repeat=1)
    s = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    step = jax.jit(wrapped.step)
    for _ in range(6):
        s = step(s, jnp.zeros((2, 7)))
    assert s.obs.shape == (2, 24) and np.all(np.isfinite(s.obs))
    assert "truncation" in s.info


def test_autoreset_draws_fresh_layout(env):
    wrapped = wrap_for_training(env, num_envs=2)
    s = jax.jit(wrapped.reset)(jax.random.PRNGKey(0))
    first = np.asarray(s.pipeline_state.layout)
    s = jax.jit(wrapped.step)(s, jnp.full((2, 7), jnp.nan))  # NaN: both episodes end (invalid) at once
    assert np.all(np.asarray(s.done) == 1.0)
    assert int(s.pipeline_state.step[0]) == 0  # already reset
    assert not np.allclose(np.asarray(s.pipeline_state.layout), first)


@pytest.mark.parametrize("task", ["cube_to_container", "cube_to_target_container", "cube_to_fixture"])
def test_layout_splits_are_disjoint(task):
    """Tuning and selection use the validation sets; the evaluation sets report once: each its size, no layout shared
    by any two of the four sets, every one inside the table region."""
    import itertools

    from irr_jax.envs.assets import load_layouts
    from irr_jax.envs.layouts import SPLITS, validate_layouts

    sets = {name: load_layouts(task, name) for name in SPLITS}
    assert {name: a.shape for name, a in sets.items()} == {
        "evaluation": (50, LAYOUT_SIZE), "validation": (50, LAYOUT_SIZE), "evaluation200": (200, LAYOUT_SIZE),
        "validation100": (100, LAYOUT_SIZE)}
    for a in sets.values():
        validate_layouts(a, EnvConfig(task=task))
    for (na, a), (nb, b) in itertools.combinations(sets.items(), 2):
        gaps = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=-1)  # cube positions, every pair
        assert gaps.min() > 1e-4, (na, nb)
    with pytest.raises(ValueError, match="unknown layout split"):
        load_layouts(task, "test")


def test_package_import_prints_nothing_on_stdout():
    """Commands print their JSON on stdout; MJX's import-time Warp messages must not land there."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", "import irr_jax.envs, irr_jax.evaluation, irr_jax.agents.sac"],
                         capture_output=True, text=True, check=True)
    assert res.stdout == "", res.stdout
