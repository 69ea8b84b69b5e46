"""Reward equations against a float64 NumPy reference (hypothesis), banks, splits, calibration, metrics."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from irr_jax.rewards import (
    AblationGrid,
    EmbeddingSpec,
    ReferenceBank,
    RewardHead,
    knn_distance,
    metrics,
    normalize,
    persistence,
    run_ablation,
    score,
    select_tau,
    split_episodes,
    terminal_reward,
    threshold_calibrated,
    threshold_positive_only,
    threshold_unsupervised,
)

jax.config.update("jax_default_matmul_precision", "highest")
SPEC = EmbeddingSpec("dinosiglip_224", "abc123", "mean", "resize-naive", 224)


def ref_knn(z, bank, k, mask=None):
    z, bank = np.asarray(z, np.float64), np.asarray(bank, np.float64)
    if mask is not None:
        bank = bank[np.asarray(mask)]
    d = ((z[..., None, :] - bank) ** 2).sum(-1)
    return np.sort(d, axis=-1)[..., :k].mean(-1)


# Small fixed shapes keep one compilation per shape across hypothesis examples.
arrays = st.integers(0, 2**31 - 1).map(lambda s: np.random.default_rng(s))


@settings(max_examples=25, deadline=None)
@given(rng=arrays, k=st.integers(1, 6))
def test_knn_matches_float64_reference(rng, k):
    z = normalize(jnp.asarray(rng.normal(size=(3, 4, 16)), jnp.float32))
    bank = normalize(jnp.asarray(rng.normal(size=(24, 16)), jnp.float32))
    mask = rng.random(24) < 0.7
    mask[:6] = True
    got = np.asarray(knn_distance(z, bank, k, jnp.asarray(mask)))
    np.testing.assert_allclose(got, ref_knn(z, bank, k, mask), rtol=1e-5, atol=1e-6)
    chunked = np.asarray(knn_distance(z, bank, k, jnp.asarray(mask), chunk_size=7))
    np.testing.assert_allclose(chunked, got, rtol=1e-6, atol=1e-7)


@settings(max_examples=25, deadline=None)
@given(rng=arrays, tau=st.floats(0.01, 10.0))
def test_normalize_score_persistence_match_reference(rng, tau):
    f = rng.normal(size=(5, 16)) * rng.uniform(0.1, 10)
    z = np.asarray(normalize(jnp.asarray(f, jnp.float32), 1e-6))
    np.testing.assert_allclose(z, f / (np.linalg.norm(f, axis=-1, keepdims=True) + 1e-6), rtol=1e-5)
    d = rng.uniform(0, 4, size=(5, 3))
    s = np.asarray(score(jnp.asarray(d, jnp.float32), tau))
    np.testing.assert_allclose(s, np.exp(-d / tau), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.asarray(persistence(jnp.asarray(s))), s.min(-1))


def test_bank_order_invariance_duplicates_and_single_reference():
    rng = np.random.default_rng(0)
    z = normalize(jnp.asarray(rng.normal(size=(8, 16)), jnp.float32))
    bank = normalize(jnp.asarray(rng.normal(size=(12, 16)), jnp.float32))
    perm = rng.permutation(12)
    np.testing.assert_allclose(knn_distance(z, bank, 3), knn_distance(z, bank[perm], 3), rtol=1e-6)
    dup = jnp.concatenate([bank[:1], bank[:1], bank[1:]])
    # the nearest reference duplicated: k=2 mean equals its distance when it is the nearest
    d1 = knn_distance(bank[:1], dup, 2)
    assert float(d1[0]) == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(knn_distance(z, bank[:1], 1), ref_knn(z, bank[:1], 1), rtol=1e-5)
    mask = jnp.zeros(12, bool).at[:4].set(True)
    np.testing.assert_allclose(knn_distance(z, bank, 4, mask), ref_knn(z, bank, 4, np.asarray(mask)), rtol=1e-5)


def test_terminal_reward_validity():
    rng = np.random.default_rng(1)
    bank = normalize(jnp.asarray(rng.normal(size=(10, 8)), jnp.float32))
    win = jnp.stack([bank[:3], normalize(jnp.asarray(rng.normal(size=(3, 8)), jnp.float32))])  # [2, m=3, d]
    valid = jnp.ones((2, 3), bool)
    r = np.asarray(terminal_reward(win, valid, bank, 1, 0.1))
    assert r[0] == pytest.approx(1.0, abs=1e-5) and 0 <= r[1] < 1
    assert np.all(np.asarray(terminal_reward(win, jnp.zeros((2, 3), bool), bank, 1, 0.1)) == 0)  # all invalid
    stale = valid.at[0, 1].set(False)
    assert float(terminal_reward(win, stale, bank, 1, 0.1)[0]) == 0.0
    nan = win.at[0, 2, 0].set(jnp.nan)
    assert float(terminal_reward(nan, valid, bank, 1, 0.1)[0]) == 0.0
    aborted = jnp.array([True, False])
    assert float(terminal_reward(win, valid, bank, 1, 0.1, aborted=aborted)[0]) == 0.0


def test_bad_inputs():
    bank = jnp.ones((4, 8))
    with pytest.raises(ValueError, match="empty"):
        knn_distance(jnp.ones((2, 8)), jnp.ones((0, 8)), 1)
    with pytest.raises(ValueError, match="larger than the number of valid"):
        knn_distance(jnp.ones((2, 8)), bank, 3, jnp.array([True, True, False, False]))
    with pytest.raises(ValueError, match="dimension mismatch"):
        knn_distance(jnp.ones((2, 7)), bank, 1)
    with pytest.raises(ValueError, match="tau must be > 0"):
        score(jnp.ones(3), 0.0)
    with pytest.raises(ValueError, match="no valid rows"):
        knn_distance(jnp.ones((2, 8)), bank, 1, jnp.zeros(4, bool))


def test_reference_bank_roundtrip_task_selection_and_spec(tmp_path):
    rng = np.random.default_rng(2)
    z = np.asarray(normalize(jnp.asarray(rng.normal(size=(9, 16)), jnp.float32)))
    tasks = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1])
    bank = ReferenceBank.from_endpoints(z, tasks, [f"ep{i}" for i in range(9)], ["s0"] * 5 + ["s1"] * 4, SPEC, 3)
    assert bank.size(0) == 5 and bank.size(1) == 4 and bank.embeddings.shape == (3, 5, 16)
    # an endpoint of task 1 scores 1 against task 1's bank, less against task 0's
    assert float(bank.score(jnp.asarray(z[5]), 1, 1, bank.spec, tau=0.1)) == pytest.approx(1.0, abs=1e-5)
    assert float(bank.score(jnp.asarray(z[5]), 0, 1, bank.spec, tau=0.1)) < 0.99
    with pytest.raises(ValueError, match="empty"):
        bank.task_bank(2)
    other = EmbeddingSpec("dinosiglip_224", "abc123", "grid2x2", "resize-naive", 224, dim=16)
    with pytest.raises(ValueError, match="pooling"):
        bank.distance(jnp.asarray(z[:2]), 0, 1, other)
    bank = bank.with_tau([0.2, 0.3, 0.4])
    bank.save(tmp_path / "bank")
    back = ReferenceBank.load(tmp_path / "bank")
    np.testing.assert_array_equal(back.embeddings, bank.embeddings)
    assert back.spec == bank.spec and back.tau == bank.tau and back.episode_ids == bank.episode_ids
    with pytest.raises(FileNotFoundError):
        ReferenceBank.load(tmp_path / "missing")


def test_a_garbled_or_truncated_bank_is_refused_with_one_line(tmp_path):
    """Issue 46 point 1/5: a bank carries its arrays' SHA-256; 2 kB garbled in place, or the file cut short, is a
    one-line ValueError at load (not a silent load, not a SafetensorError traceback)."""
    rng = np.random.default_rng(3)
    z = np.asarray(normalize(jnp.asarray(rng.normal(size=(300, 16)), jnp.float32)))
    bank = ReferenceBank.from_endpoints(z, np.arange(300) % 2, [f"ep{i}" for i in range(300)], ["s0"] * 300, SPEC, 2)
    bank.save(tmp_path / "bank")
    arrays = tmp_path / "bank.safetensors"
    good = arrays.read_bytes()
    assert len(good) > 4096
    garbled = bytearray(good)
    garbled[-3000:-1000] = rng.integers(0, 256, 2000, dtype=np.uint8).tobytes()
    for name, raw in (("garbled", bytes(garbled)), ("truncated", good[: len(good) // 2])):
        arrays.write_bytes(raw)
        with pytest.raises(ValueError, match="SHA-256 .* differs") as e:
            ReferenceBank.load(tmp_path / "bank")
        assert "\n" not in str(e.value), name
    # without the hash (a bank written before it existed), a truncated file is still one line, not a traceback
    meta = tmp_path / "bank.json"
    meta.write_text(meta.read_text().replace('"weights_sha256"', '"old_sha256"'))
    with pytest.raises(ValueError, match="unreadable"):
        ReferenceBank.load(tmp_path / "bank")
    arrays.write_bytes(good)
    np.testing.assert_array_equal(ReferenceBank.load(tmp_path / "bank").embeddings, bank.embeddings)


def test_splits_are_disjoint_by_session_and_episode():
    eps = [f"ep{i}" for i in range(40)]
    sessions = [f"s{i // 8}" for i in range(40)]
    sp = split_episodes(eps, sessions, by="session")
    sess = np.asarray(sessions)
    assert not set(sess[sp["train"]]) & set(sess[sp["test"]])
    assert sum(len(v) for v in sp.values()) == 40
    with pytest.raises(ValueError, match="appears twice"):
        ReferenceBank.from_endpoints(np.ones((2, 4)), [0, 0], ["a", "a"], ["s", "s"], SPEC, 1)
    from irr_jax.rewards import check_disjoint
    with pytest.raises(ValueError, match="both"):
        check_disjoint({"train": np.array([0, 1]), "test": np.array([1])}, ["a", "b"])


def test_tau_rule_and_thresholds_known_answers():
    # bank of 4 points on a line: leave-one-out 1-NN squared distances are 1, 1, 1, 4 -> median 1
    bank = jnp.array([[0.0], [1.0], [2.0], [4.0]])
    assert select_tau(bank, 1) == pytest.approx(1.0 / np.log(2), rel=1e-5)
    t = threshold_positive_only([0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.05], acceptance=0.9)
    assert t.eta == pytest.approx(0.1) and t.labels_used == 0 and t.sensitivity == pytest.approx(0.9)
    scores = np.array([0.9, 0.8, 0.7, 0.6, 0.65, 0.3, 0.2])
    labels = np.array([1, 1, 1, 1, 0, 0, 0])
    t = threshold_calibrated(scores, labels, target_sensitivity=0.75)
    assert t.eta == pytest.approx(0.7) and t.false_positive_rate == 0.0 and t.labels_used == 7
    t = threshold_calibrated(scores, labels, target_sensitivity=1.0)
    assert t.eta == pytest.approx(0.6) and t.false_positive_rate == pytest.approx(1 / 3)


def test_unsupervised_threshold_splits_two_groups_without_labels():
    # gated-out attempts (0) are left out; the scored ones form {0.50, 0.52, 0.55, 0.56} and {0.74 ... 0.81}: the
    # between-class variance peaks at the gap, so eta is the high group's lowest score
    low, high = [0.50, 0.52, 0.55, 0.56], [0.74, 0.75, 0.76, 0.78, 0.80, 0.81]
    scores = np.r_[np.zeros(7), high, low]
    t = threshold_unsupervised(scores)
    assert t.eta == pytest.approx(0.74) and t.labels_used == 0 and np.isnan(t.sensitivity)
    assert t.rule == "unsupervised(otsu, n=10)"
    # an unequal split: one high outlier group of 2 against 8 low; the cut still falls in the widest gap
    t = threshold_unsupervised(np.r_[0.30, 0.31, 0.32, 0.33, 0.34, 0.35, 0.36, 0.37, 0.90, 0.91])
    assert t.eta == pytest.approx(0.90)
    with pytest.raises(ValueError, match="at least 10 attempts scored above 0"):
        threshold_unsupervised(np.r_[np.zeros(20), 0.5, 0.7])
    with pytest.raises(ValueError, match="same score"):
        threshold_unsupervised(np.full(12, 0.6))
    with pytest.raises(ValueError, match="finite 1-D"):
        threshold_unsupervised(np.r_[np.full(12, 0.6), np.nan])


def test_metrics_known_answers():
    s = jnp.array([0.9, 0.8, 0.7, 0.4, 0.6, 0.3, 0.7])
    y = jnp.array([1, 1, 1, 1, 0, 0, 0])
    # pairs (pos > neg): 0.9,0.8 beat all 3; 0.7 beats 0.6, 0.3 and ties 0.7; 0.4 beats 0.3 -> (3+3+2.5+1)/12
    assert float(metrics.auc(s, y)) == pytest.approx(9.5 / 12)
    fpr, eta = metrics.fpr_at_sensitivity(s, y, 0.75)
    assert float(eta) == pytest.approx(0.7) and float(fpr) == pytest.approx(1 / 3)
    sens, _ = metrics.sensitivity_at_fpr(s, y, 0.0)
    assert float(sens) == pytest.approx(0.5)  # must reject 0.7: accepts 0.9, 0.8
    cat = jnp.array([-1, -1, -1, -1, 0, 1, 0])
    np.testing.assert_allclose(metrics.per_category_fpr(s, cat, 0.65, 2), [0.5, 0.0])
    fprs, tprs, _ = metrics.roc_curve(np.asarray(s), np.asarray(y))
    assert fprs[-1] == 1.0 and tprs[-1] == 1.0



def test_acceptance_and_summary_count_the_decisions():
    # eta 0.65 accepts 0.9, 0.8, 0.7 (successes) and 0.7 (a failure): FPR 1/3, sensitivity 3/4, precision 3/4
    s = np.array([0.9, 0.8, 0.7, 0.4, 0.6, 0.3, 0.7])
    y = np.array([1, 1, 1, 1, 0, 0, 0], bool)
    rep = metrics.summary(s, y, 0.65)
    assert rep["accepted"] == 4 and rep["eta"] == pytest.approx(0.65) and rep["auc"] == pytest.approx(9.5 / 12)
    assert (rep["fpr"], rep["sensitivity"], rep["precision"]) == pytest.approx((1 / 3, 3 / 4, 3 / 4))
    lo, hi = rep["fpr_wilson95"]
    assert lo < 1 / 3 < hi and 0.0 <= lo and hi <= 1.0
    assert metrics.acceptance(s >= 0.65, y) == {k: v for k, v in rep.items() if k not in ("eta", "auc")}
    none = metrics.acceptance(np.zeros(3, bool), np.ones(3, bool))  # no failure, nothing accepted
    assert none["fpr"] is None and none["precision"] is None and none["sensitivity"] == 0.0
    with pytest.raises(ValueError, match="shape"):
        metrics.acceptance(np.zeros(3, bool), np.ones(4, bool))

def test_reward_head_learns_separable_embeddings():
    rng = np.random.default_rng(3)
    z = rng.normal(size=(64, 8)).astype(np.float32)
    y = (z[:, 0] > 0).astype(np.float32)
    head = RewardHead.fit(z, y, jax.random.PRNGKey(0), steps=300)
    acc = np.mean((np.asarray(head(z)) > 0.5) == (y > 0.5))
    assert acc >= 0.95 and head.labels_used == 64


def test_ablation_grid_orders_configurations():
    rng = np.random.default_rng(4)
    centre = rng.normal(size=16)
    bank = np.asarray(normalize(jnp.asarray(centre + 0.1 * rng.normal(size=(30, 16)), jnp.float32)))
    good = centre + 0.1 * rng.normal(size=(40, 3, 16))
    bad = centre + 0.1 * rng.normal(size=(40, 3, 16)) + rng.normal(size=(40, 1, 16))
    bad[:20, -1] = centre  # transient matches on the last frame only: persistence must reject these
    windows = np.asarray(normalize(jnp.asarray(np.concatenate([good, bad]), jnp.float32)))
    labels = np.r_[np.ones(40), np.zeros(40)]
    cats = np.r_[-np.ones(40), np.zeros(20), np.ones(20)].astype(int)
    grid = AblationGrid(ks=(1, 5), taus=(0.1, 1.0), ms=(1, 3), bank_sizes=(1, 0))
    rows = run_ablation({"fused/mean": (windows, bank)}, labels, cats, ("transient", "beside"), grid)
    assert len(rows) == 2 * 2 * 2 * 2 - 4  # k=5 > single-reference bank: dropped (2 taus x 2 ms)
    best = {(r["m"], r["k"], r["bank_size"]): r for r in rows if r["tau"] == 0.1}
    assert best[(3, 5, 30)]["auc"] > best[(1, 5, 30)]["auc"]  # persistence helps against transient matches
    assert best[(3, 5, 30)]["fpr[transient]"] <= best[(1, 5, 30)]["fpr[transient]"]


def test_ablation_report_script(tmp_path):
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "scripts" / "reward_ablation.py"
    spec = importlib.util.spec_from_file_location("reward_ablation", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    variants, labels, cats, names = mod.synthetic(w=60, d=16)
    grid = AblationGrid(ks=(1, 3), taus=(0.1,), ms=(1, 3), bank_sizes=(10, 0))
    rows = run_ablation(variants, labels, cats, names, grid)
    mod.write_tables(rows, tmp_path)
    mod.plot_best(rows, variants, labels, cats, names, grid, tmp_path)
    assert (tmp_path / "ablation.csv").read_text().count("\n") == len(rows) + 1
    assert (tmp_path / "roc_hist.png").stat().st_size > 1000


def test_success_decision_eq6_threshold_and_aborts():
    from irr_jax.rewards import success_decision

    r = jnp.array([0.0, 0.2, 0.5, 0.50001, 1.0])
    np.testing.assert_array_equal(np.asarray(success_decision(r, 0.5)), [0, 0, 1, 1, 1])  # r_T >= eta
    # eta 0 would accept everything by the inequality alone; an aborted attempt (r_T = 0) is still rejected
    np.testing.assert_array_equal(np.asarray(success_decision(r, 0.0)), [0, 1, 1, 1, 1])
    assert success_decision(r, 0.5).dtype == jnp.float32


def test_auc_by_task_ranks_within_each_task_and_skips_one_outcome_tasks():
    from irr_jax.rewards.metrics import auc_by_task

    # task 0 ranks perfectly on its own; task 1's scores sit lower but rank its pair backwards; task 2 has no failure.
    # Pooled, task 1's lower scale would mix into task 0's ranking: per task it does not.
    scores = np.array([0.9, 0.8, 0.2, 0.1, 0.05, 0.06, 0.5])
    success = np.array([1, 1, 0, 0, 1, 0, 1], bool)
    task = np.array([0, 0, 0, 0, 1, 1, 2])
    assert auc_by_task(scores, success, task) == {0: pytest.approx(1.0), 1: pytest.approx(0.0)}


def test_auc_interval_is_a_bootstrap_over_windows():
    from irr_jax.rewards.metrics import auc_interval

    y = np.arange(40) % 2 == 0
    assert auc_interval(np.where(y, 1.0, 0.0), y) == (1.0, 1.0)  # separated in every resample
    rng = np.random.default_rng(0)
    s, yy = rng.normal(size=400), rng.random(400) < 0.5  # unrelated: around 0.5, about +- 2 / sqrt(12 n / 4) wide
    lo, hi = auc_interval(s, yy)
    assert lo < 0.5 < hi and 0.06 < hi - lo < 0.16
    assert auc_interval(s, yy) == (lo, hi)  # seeded
    with pytest.raises(ValueError, match="n >= 2"):
        auc_interval(s[:1], yy[:1])
