"""`replace_rows`: a batched function on the selected rows only, equal row for row to computing it on all rows; the
learner's resets of the envs whose episode ended are exactly the all-env resets it replaced."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.agents.row_gather import default_row_chunk, replace_rows


def _fn(x):
    return {"double": 2.0 * x["a"] + 1.0, "total": x["a"].sum(-1) + x["b"]}


def test_selected_rows_are_replaced_by_fn_and_fn_runs_once_per_chunk():
    n = 10
    rng = np.random.default_rng(0)
    inputs = {"a": jnp.asarray(rng.normal(size=(n, 3)), jnp.float32), "b": jnp.arange(n, dtype=jnp.float32)}
    base = {"double": jnp.full((n, 3), -7.0), "total": jnp.full(n, -7.0)}
    calls = []

    def counted(x):  # a host callback per loop iteration: how many chunks fn ran on
        jax.debug.callback(lambda: calls.append(1))
        return _fn(x)

    want_all = _fn(inputs)
    for chunk in (1, 3, n):
        run = jax.jit(lambda m, chunk=chunk: replace_rows(counted, m, inputs, base, chunk))
        for on in ([], [9], [0, 4], [1, 2, 3, 5, 8], list(range(n))):
            mask = np.isin(np.arange(n), on)
            calls.clear()
            got = jax.block_until_ready(run(jnp.asarray(mask)))
            for key in base:
                want = np.where(mask.reshape((n,) + (1,) * (base[key].ndim - 1)), want_all[key], base[key])
                np.testing.assert_array_equal(np.asarray(got[key]), want, err_msg=f"chunk {chunk}, rows {on}")
            assert len(calls) == -(-len(on) // chunk), f"chunk {chunk}, rows {on}: {len(calls)} iterations"
    assert default_row_chunk(8) == 1 and default_row_chunk(64) == 2
    with pytest.raises(ValueError, match="chunk must be in 1..10"):
        replace_rows(_fn, jnp.zeros(n, bool), inputs, base, 11)
    with pytest.raises(ValueError, match="must have 10 rows"):
        replace_rows(_fn, jnp.zeros(n, bool), {"a": inputs["a"][:4], "b": inputs["b"][:4]}, base)


def test_the_learners_resets_equal_resetting_every_env(env):
    """The finished envs get split(key, N)[i]'s fresh episode, the others keep their state, leaf for leaf."""
    n = 4
    keys = jax.random.split(jax.random.PRNGKey(1), n)
    reset_all = jax.jit(jax.vmap(env.reset))
    running = reset_all(jax.random.split(jax.random.PRNGKey(2), n))  # stand-in for the stepped states
    fresh = reset_all(keys)
    gathered = jax.jit(lambda done: replace_rows(jax.vmap(env.reset), done, keys, running, 1))
    for on in ([2], [0, 3]):
        done = np.isin(np.arange(n), on)
        got = gathered(jnp.asarray(done))
        for g, f, r in zip(jax.tree.leaves(got), jax.tree.leaves(fresh), jax.tree.leaves(running), strict=True):
            want = np.where(done.reshape((n,) + (1,) * (np.ndim(f) - 1)), f, r)
            np.testing.assert_array_equal(np.asarray(g), want)


def test_the_learner_refuses_a_reset_chunk_outside_its_envs(env):
    from irr_jax.agents.sac import ResidualSAC, SACConfig
    from irr_jax.policies import imperfect_policy

    with pytest.raises(ValueError, match=r"reset_chunk must be in 0..num_envs \(2; 0 = N/32\), got 3"):
        ResidualSAC(env, imperfect_policy, SACConfig(num_envs=2, batch_size=2, buffer_capacity=8, reset_chunk=3))
