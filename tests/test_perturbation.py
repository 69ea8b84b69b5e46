"""DART pushes: their law (rate, length, speed, direction), their determinism, and their input checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.data.perturbation import PerturbationConfig, PerturbationState, perturbation_step


def _run(config, key, steps=40):
    state, pushes = PerturbationState.initial(), []
    for k in jax.random.split(key, steps):
        state, push = perturbation_step(state, k, config)
        pushes.append(np.asarray(push))
    return np.stack(pushes)


def test_pushes_follow_their_law():
    cfg = PerturbationConfig(rate=1.0, steps=(3, 3), speed_m_per_step=(0.004, 0.010))
    pushes = _run(cfg, jax.random.PRNGKey(0))
    speed = np.linalg.norm(pushes, axis=1)
    assert np.all((speed >= 0.004 - 1e-7) & (speed <= 0.010 + 1e-7))  # a push on every step at rate 1
    # each push holds its velocity for exactly 3 steps, then a new one is drawn
    for start in range(0, 39, 3):
        np.testing.assert_allclose(pushes[start], pushes[start + 1], atol=1e-7)
        np.testing.assert_allclose(pushes[start], pushes[start + 2], atol=1e-7)
        if start + 3 < len(pushes):
            assert np.abs(pushes[start] - pushes[start + 3]).max() > 1e-6
    # mostly sideways: the vertical part within the configured band of the horizontal unit vector
    up = pushes[:, 2] / np.linalg.norm(pushes[:, :2], axis=1)
    assert np.all((up >= -0.2 - 1e-5) & (up <= 0.5 + 1e-5))
    assert not np.any(_run(PerturbationConfig(rate=0.0), jax.random.PRNGKey(0)))  # off: never a push
    sparse = _run(PerturbationConfig(rate=0.05, steps=(2, 6)), jax.random.PRNGKey(3), steps=400)
    pushed = np.any(sparse != 0, axis=1).mean()
    assert 0.05 < pushed < 0.35  # about rate x mean length / (1 + rate x mean length) = 0.17
    np.testing.assert_array_equal(sparse, _run(PerturbationConfig(rate=0.05, steps=(2, 6)),
                                               jax.random.PRNGKey(3), steps=400))  # the same key, the same pushes


def test_pushes_vmap_over_demonstrations():
    cfg = PerturbationConfig(rate=1.0)
    states = jax.vmap(lambda _: PerturbationState.initial())(jnp.arange(8))
    _, push = jax.vmap(lambda s, k: perturbation_step(s, k, cfg))(states, jax.random.split(jax.random.PRNGKey(1), 8))
    assert push.shape == (8, 3) and len({tuple(np.round(np.asarray(p), 6)) for p in push}) == 8


@pytest.mark.parametrize("bad, match", [({"rate": 1.5}, "rate"), ({"steps": (0, 3)}, "steps"),
                                        ({"speed_m_per_step": (0.0, 0.01)}, "speed"),
                                        ({"vertical": (0.5, -0.2)}, "vertical")])
def test_bad_perturbation_configs_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        PerturbationConfig(**bad).validate()
