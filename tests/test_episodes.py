"""Whole episodes: base policies on the 50 evaluation layouts, every termination cause, determinism, tracing."""

from __future__ import annotations

import collections
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from irr_jax.envs import EnvConfig, TerminationCause, make
from irr_jax.envs.assets import load_eval_layouts
from irr_jax.envs.rollout import rollout_episodes
from irr_jax.evaluation import summarize, wilson_interval
from irr_jax.policies import imperfect_policy, scripted_expert
from irr_jax.stats import p_text, paired_exact_test

TC = TerminationCause


def _causes(result) -> collections.Counter:
    return collections.Counter(TC(int(c)).name for c in np.asarray(result.cause))


def test_expert_succeeds_on_eval_layouts(expert_result):
    success = np.asarray(expert_result.success)
    assert success.mean() >= 0.95, _causes(expert_result)
    assert np.all(np.asarray(expert_result.completion_time)[success] < 60.0)


def test_imperfect_base_in_paper_band(imperfect_result):
    """Seed table 1: 28/50 success, failures mostly time limit, a few safety aborts."""
    s = summarize(imperfect_result)
    assert 0.46 <= s["success_rate"] <= 0.66, s
    aborts = sum(s["causes"][c.name.lower()] for c in (TC.ABORT_SINGULARITY, TC.ABORT_JOINT_LIMIT,
                                                       TC.ABORT_FORCE, TC.ABORT_TABLE_COLLISION))
    failures = s["episodes"] - s["successes"]
    assert s["causes"]["timeout"] >= 0.6 * failures, s
    assert 1 <= aborts <= 5, s
    assert 30.0 <= s["completion_time_s"]["mean"] <= 48.0, s  # seed: 39.16 +- 9.50 s
    success = np.asarray(imperfect_result.success)
    assert [c == "1" for c in s["outcomes"]] == success.tolist()  # episode by episode, layout order


def test_same_seed_same_result(env, eval_layouts, imperfect_result):
    again = rollout_episodes(env, imperfect_policy, eval_layouts, jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(again.cause), np.asarray(imperfect_result.cause))
    np.testing.assert_array_equal(np.asarray(again.steps), np.asarray(imperfect_result.steps))


def test_wilson_interval_matches_seed_table():
    lo, hi = wilson_interval(28, 50)
    assert lo == pytest.approx(0.423, abs=5e-4) and hi == pytest.approx(0.688, abs=5e-4)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_paired_exact_test_binomial_tails():
    # 10 improved, 0 worsened: both one-sided tails of Binomial(10, 1/2) at 0 -> 2 / 2**10
    r = paired_exact_test("0" * 10 + "1" * 5, "1" * 15)
    assert (r["improved"], r["worsened"], r["episodes"]) == (10, 0, 15) and r["p_value"] == pytest.approx(2 / 1024)
    # 6 vs 2 of 8 discordant: 2 * (C(8,0) + C(8,1) + C(8,2)) / 256 = 74 / 256; concordant episodes do not count
    r = paired_exact_test("000000" + "11" + "0110", "111111" + "00" + "0110")
    assert (r["improved"], r["worsened"]) == (6, 2) and r["p_value"] == pytest.approx(74 / 256)
    assert paired_exact_test("0101", "0101")["p_value"] == 1.0  # no discordant episode: no evidence
    with pytest.raises(ValueError, match="length"):
        paired_exact_test("01", "011")
    with pytest.raises(ValueError, match="only"):
        paired_exact_test("0x", "01")


def test_p_values_print_three_decimals_or_below_one_thousandth():
    assert p_text(74 / 256) == "p = 0.289" and p_text(2 / 1024) == "p = 0.002"
    assert p_text(2.98e-8) == "p < 0.001" and p_text(2.98e-8, sep="") == "p<0.001"
    assert p_text(0.118469, sep="") == "p=0.118"


def test_timeout_and_rollout_traced_once(eval_layouts):
    env = make("cube_to_container", episode_time=1.0)
    traces = []

    def still(obs, rng):
        traces.append(1)  # runs only while tracing
        return jnp.zeros((5, 7)).at[:, 6].set(-1.0)

    r1 = rollout_episodes(env, still, eval_layouts[:2], jax.random.PRNGKey(0))
    r2 = rollout_episodes(env, still, eval_layouts[2:4], jax.random.PRNGKey(1))
    assert len(traces) == 1
    assert np.all(np.asarray(r1.cause) == TC.TIMEOUT) and np.all(np.asarray(r2.cause) == TC.TIMEOUT)
    assert np.all(np.asarray(r1.steps) == env.config.max_attempt_steps + env.config.window_steps)


def _with_safety(**kw) -> EnvConfig:
    base = EnvConfig()
    return dataclasses.replace(base, safety=dataclasses.replace(base.safety, **kw))


@pytest.mark.parametrize("config, cause", [
    (_with_safety(min_manipulability=1.0), TC.ABORT_SINGULARITY),
    (_with_safety(joint_limit_tolerance=1.9), TC.ABORT_JOINT_LIMIT),
    (_with_safety(min_link_height=0.25), TC.ABORT_TABLE_COLLISION),
])
def test_safety_abort_thresholds(config, cause, eval_layouts):
    env = make("cube_to_container", config)
    r = rollout_episodes(env, scripted_expert, eval_layouts[:1], jax.random.PRNGKey(0))
    assert int(r.cause[0]) == cause
    assert int(r.steps[0]) == 1 + env.config.window_steps  # aborts at the first step, then the window


def test_pressing_into_table_aborts_on_force(eval_layouts):
    """Lower S's floor below the table and drive the pads down into it: the wrist force trips the abort."""
    base = EnvConfig()
    cfg = dataclasses.replace(base, constraints=dataclasses.replace(base.constraints,
                                                                    workspace_low=(0.18, -0.4, 0.05)))
    env = make("cube_to_container", cfg)

    def press(obs, rng):
        return jnp.zeros((5, 7)).at[:, 2].set(-0.03).at[:, 6].set(-1.0)

    r = rollout_episodes(env, press, eval_layouts[:1], jax.random.PRNGKey(0))
    assert int(r.cause[0]) == TC.ABORT_FORCE


def _expert_to(where):
    def policy(obs, rng):
        priv = obs["privileged"]
        return scripted_expert({**obs, "privileged": where(priv)}, rng)

    return policy


def test_release_outside_container_is_failure(env, eval_layouts):
    # Container "perceived" 0.2 m beside the real one: the expert releases the cube on the bare table.
    away = _expert_to(lambda p: p.at[11].add(jnp.where(p[11] > 0, -0.2, 0.2)))
    r = rollout_episodes(env, away, eval_layouts[:2], jax.random.PRNGKey(0))
    assert np.all(np.asarray(r.cause) == TC.FAILURE), _causes(r)


def test_wrong_container_and_target_task():
    env = make("cube_to_target_container")
    layouts = jnp.asarray(load_eval_layouts("cube_to_target_container")[:3])
    good = rollout_episodes(env, scripted_expert, layouts, jax.random.PRNGKey(0))
    assert np.all(np.asarray(good.success)), _causes(good)
    swapped = _expert_to(lambda p: p.at[10:13].set(p[13:16]).at[13:16].set(p[10:13]))
    bad = rollout_episodes(env, swapped, layouts, jax.random.PRNGKey(0))
    assert np.all(np.asarray(bad.cause) == TC.WRONG_CONTAINER), _causes(bad)
