"""How hard each fixed layout set is for a base policy, and whether a low score is the layouts, the seed or the policy.

    record = outcome_runs(policy, env, splits=("evaluation", "validation", "evaluation200"), seeds=(0, 1, 2))
    runs = runs_from_record(record)
    report = difficulty_report(runs, {s: load_layouts(task, s) for s in runs})

A base policy on the fixed layouts of a split, once per seed (the seed draws the arm's home-pose noise and the
scene's randomization; a deterministic policy such as the visual pi_0 differs between seeds only through them),
gives an outcome matrix [seeds, layouts]. From the matrices of several splits the report separates three causes of a
split's low rate:
- seed: the spread of one split's count over seeds, and the chance of a seed's count as low as the one reported
  given each layout's success probability estimated from the *other* seeds (a Poisson-binomial tail);
- layouts: each layout's success averaged over seeds; the chance that `reference` (default "evaluation", 50
  layouts) is drawn as hard from the pool of every other split's layouts (a resampling test: random sets of the
  same size drawn from the pool, their mean success against the reference's);
- what makes a layout hard: a logistic fit of success on the layout's geometry (`layout_features`) over the other
  splits' episodes, and its predicted rate for the reference set against the observed one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from irr_jax.evaluation import evaluate
from irr_jax.stats import paired_exact_test, wilson_interval

FEATURES = ("cube_reach_m", "cube_lateral_m", "cube_yaw_abs_rad", "container_reach_m", "cube_to_container_m")


def outcome_runs(policy: Callable, env, splits: Iterable[str], seeds: Iterable[int], done: dict | None = None,
                 on_run: Callable[[str, int, dict], None] | None = None) -> dict:
    """`irr_jax.evaluation.evaluate` of `policy` on each split's fixed layouts once per seed, as the record
    {split: {str(seed): {"outcomes": one "0"/"1" per layout, "causes", "wall_s"}}} (`runs_from_record` reads it).
    `done`: a record measured before; its (split, seed) entries are kept, the missing ones added to it in place.
    `on_run(split, seed, record)` is called after each new evaluation (progress, or saving as it goes)."""
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("outcome_runs needs at least one seed")
    record = {} if done is None else done
    for split in splits:
        for seed in seeds:
            if str(seed) in record.get(split, {}):
                continue
            summary = evaluate(policy, env=env, split=split, seed=seed)
            record.setdefault(split, {})[str(seed)] = {k: summary[k] for k in ("outcomes", "causes", "wall_s")}
            if on_run is not None:
                on_run(split, seed, record)
    return record


def runs_from_record(record: dict, splits: Iterable[str] | None = None, seeds: Iterable[int] | None = None) -> dict:
    """{split: {"seeds", "outcomes": [per seed], "causes": [per seed]}} (what the reports take) of an
    `outcome_runs` record: the given splits and seeds (default: every split, each with all its seeds in order)."""
    out = {}
    for split in (record if splits is None else splits):
        keys = sorted(record[split], key=int) if seeds is None else [str(int(k)) for k in seeds]
        out[split] = {"seeds": [int(k) for k in keys], "outcomes": [record[split][k]["outcomes"] for k in keys],
                      "causes": [record[split][k].get("causes") for k in keys]}
    return out


def layout_features(layouts: np.ndarray) -> np.ndarray:
    """[N, len(FEATURES)] geometry of each layout (m, rad): the cube's distance from the robot's base axis, its
    lateral offset |y|, its |yaw|, the container's distance from the base axis, and the cube-container distance."""
    a = np.asarray(layouts, np.float64)
    if a.ndim != 2 or a.shape[1] < 6:
        raise ValueError(f"layouts must be [N, >= 6] (cube x, y, yaw, container x, y, yaw, ...); got {a.shape}")
    return np.stack([np.hypot(a[:, 0], a[:, 1]), np.abs(a[:, 1]), np.abs(a[:, 2]), np.hypot(a[:, 3], a[:, 4]),
                     np.hypot(a[:, 0] - a[:, 3], a[:, 1] - a[:, 4])], axis=1)


def _matrix(run: dict) -> np.ndarray:
    m = np.array([[c == "1" for c in s] for s in run["outcomes"]], dtype=bool)
    if m.ndim != 2 or m.shape[1] == 0:
        raise ValueError("a run's outcome strings must be non-empty and of equal length")
    return m


def poisson_binomial_cdf(p: np.ndarray, k: int) -> float:
    """P(sum of independent Bernoulli(p_i) <= k), exactly (dynamic programming over the p_i)."""
    dist = np.zeros(len(p) + 1)
    dist[0] = 1.0
    for q in np.asarray(p, np.float64):
        dist[1:] = dist[1:] * (1 - q) + dist[:-1] * q
        dist[0] *= 1 - q
    return float(dist[: k + 1].sum())


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1e-3, iterations: int = 50) -> np.ndarray:
    """Weights [1 + F] (intercept first) of a logistic regression of y in {0, 1} on standardized x, by Newton's
    method with a small L2 penalty (the intercept unpenalized)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    xb = np.hstack([np.ones((len(x), 1)), x])
    w = np.zeros(xb.shape[1])
    pen = np.full(xb.shape[1], l2)
    pen[0] = 0.0
    for _ in range(iterations):
        p = 1 / (1 + np.exp(-xb @ w))
        grad = xb.T @ (p - y) + pen * w
        hess = (xb * (p * (1 - p))[:, None]).T @ xb + np.diag(pen + 1e-9)
        w -= np.linalg.solve(hess, grad)
    return w


def _split_summary(m: np.ndarray) -> dict:
    counts = m.sum(axis=1)
    k, n = int(m.sum()), int(m.size)
    per_layout = m.mean(axis=0)
    return {"layouts": int(m.shape[1]), "seeds": int(m.shape[0]), "per_seed_successes": counts.tolist(),
            "pooled": {"successes": k, "episodes": n, "success_rate": k / n, "wilson95": list(wilson_interval(k, n))},
            "seed_range": [int(counts.min()), int(counts.max())],
            "layouts_that_flip_between_seeds": int(((per_layout > 0) & (per_layout < 1)).sum()),
            "layouts_never_solved": int((per_layout == 0).sum()), "layouts_always_solved": int((per_layout == 1).sum()),
            "seeds_identical": bool((m == m[0]).all())}


def difficulty_report(runs: dict, layouts: dict, reference: str = "evaluation", reported_seed: int = 0,
                      draws: int = 20000, seed: int = 0) -> dict:
    """The report of the module docstring. runs: `outcome_runs`' value; layouts: {split: [N, F]} the same splits'
    layouts in the same order. `reported_seed`: the seed whose count on `reference` was the reported one."""
    if reference not in runs:
        raise ValueError(f"reference split {reference!r} not among the runs {sorted(runs)}")
    if set(runs) - set(layouts):
        raise ValueError(f"layouts missing for {sorted(set(runs) - set(layouts))}")
    mats = {s: _matrix(r) for s, r in runs.items()}
    for s, m in mats.items():
        if m.shape[1] != len(layouts[s]):
            raise ValueError(f"split {s}: {m.shape[1]} outcomes per seed but {len(layouts[s])} layouts")
    out = {"splits": {s: _split_summary(m) for s, m in mats.items()}, "reference": reference}
    ref = mats[reference]
    others = [s for s in mats if s != reference]

    seed_test = None  # is the reported count a low draw of the seed, given the reference layouts?
    ref_seeds = runs[reference]["seeds"]
    if reported_seed in ref_seeds and len(ref_seeds) > 1:
        i = ref_seeds.index(reported_seed)
        rest = np.delete(ref, i, axis=0).mean(axis=0)
        k = int(ref[i].sum())
        seed_test = {"reported_seed": reported_seed, "reported_successes": k,
                     "expected_from_other_seeds": float(rest.sum()),
                     "p_at_most_reported": poisson_binomial_cdf(rest, k)}
    out["seed"] = seed_test

    if others:  # are the reference layouts a hard draw from the pool of every other split's layouts?
        pool = np.concatenate([mats[s].mean(axis=0) for s in others])
        rng = np.random.default_rng(seed)
        n = ref.shape[1]
        means = pool[rng.integers(0, len(pool), size=(draws, n))].mean(axis=1)
        ref_mean = float(ref.mean())
        out["layouts"] = {"reference_mean_success": ref_mean, "pool_layouts": int(len(pool)),
                          "pool_mean_success": float(pool.mean()),
                          "p_draw_at_most_reference": float((means <= ref_mean).mean()),
                          "draws": draws}
        x = np.concatenate([np.tile(layout_features(layouts[s]), (mats[s].shape[0], 1)) for s in others])  # seed-major
        y = np.concatenate([mats[s].reshape(-1) for s in others])
        mu, sd = x.mean(axis=0), x.std(axis=0) + 1e-12
        w = fit_logistic((x - mu) / sd, y)
        xr = (layout_features(layouts[reference]) - mu) / sd
        pred = 1 / (1 + np.exp(-(w[0] + xr @ w[1:])))
        pool_pred = 1 / (1 + np.exp(-(w[0] + (x - mu) / sd @ w[1:])))
        weights = dict(zip(FEATURES, w[1:].tolist(), strict=True))
        out["geometry"] = {"features": list(FEATURES), "standardized_weights": weights,
                           "intercept": float(w[0]), "reference_predicted_success": float(pred.mean()),
                           "reference_observed_success": float(ref.mean()),
                           "pool_predicted_success": float(pool_pred.mean()),
                           "reference_feature_means": dict(zip(FEATURES, layout_features(layouts[reference])
                                                               .mean(axis=0).tolist(), strict=True)),
                           "pool_feature_means": dict(zip(FEATURES, mu.tolist(), strict=True))}
    return out


def start_sensitivity(fixed: dict, perturbed: dict) -> dict:
    """Per split in both: the fixed-start protocol's outcome string (its first seed) against each perturbed-start
    seed's on the same layouts: the counts, the layouts whose outcome differs, and the exact McNemar test
    (`irr_jax.stats.paired_exact_test`; improved = solved only with the perturbed start). fixed, perturbed:
    `outcome_runs`-shaped dicts (e.g. two `irr-jax layout-difficulty` runs.json read back)."""
    out = {}
    for split in sorted(set(fixed) & set(perturbed)):
        base = fixed[split]["outcomes"][0]
        rows = []
        for seed, o in zip(perturbed[split]["seeds"], perturbed[split]["outcomes"], strict=True):
            if len(o) != len(base):
                raise ValueError(f"split {split}: {len(base)} fixed-start outcomes but {len(o)} perturbed")
            t = paired_exact_test(base, o)
            rows.append({"seed": seed, "successes": o.count("1"), "flipped": t["improved"] + t["worsened"], **t})
        out[split] = {"layouts": len(base), "fixed_successes": base.count("1"), "perturbed": rows,
                      "perturbed_mean_successes": float(np.mean([r["successes"] for r in rows]))}
    return out
