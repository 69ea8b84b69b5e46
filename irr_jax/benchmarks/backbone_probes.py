"""Linear probes: what a frozen encoder's features say about the scene, on rendered scenes it never saw.

    train, test = probe_scenes(sampler, 4000, seed=1), probe_scenes(sampler, 2000, seed=2)   # fresh layouts
    report = probe_encoders({"backbone": (enc, params), "random init": (enc, enc.init(key)), "phi": ...}, train, test)

Each encoder's patch features (block depth - 2, the features pi_0 and phi read) are flattened and standardized; a
ridge regression (its penalty picked on a validation fifth of the training scenes) is fitted on the training
scenes and scored on held-out scenes with their own layouts. Targets, per camera:
- cube position (m; scenes whose cube is in view): median error (cm) and R^2;
- cube in the container (the success check's footprint and height; every scene): AUC, with a bootstrap 95 %
  interval over held-out scenes;
- gripper width (m): R^2 and median error (mm).
Controls: a randomly initialized encoder of the same architecture; the shuffled-label probe (the same fit on
permuted training labels), which must score at chance; and the raw pixels (`pixel_features`: the images
area-averaged to 24 x 24, no encoder at all), which says what the linear readout reaches from the image itself, so
an encoder below it has lost what the pixels hold and one above it has made it linear.
"""

from __future__ import annotations

import functools

import numpy as np

from irr_jax.rewards.metrics import auc, auc_interval

TARGETS = ("cube_position", "cube_in_container", "gripper_width")
LAMBDAS = (1e-1, 1e0, 1e1, 1e2, 1e3, 1e4)


def probe_scenes(sampler, n: int, seed: int, batch: int = 256) -> dict[str, np.ndarray]:
    """n scenes drawn from keys no pretraining step uses (`seed` folded with a probe tag), as NumPy arrays."""
    import jax

    fn = sampler.jitted_sample
    base = jax.random.fold_in(jax.random.PRNGKey(seed), 0x5C0BE)
    parts = []
    for i in range(0, n, batch):
        keys = jax.random.split(jax.random.fold_in(base, i), min(batch, n - i))
        parts.append({k: np.asarray(v) for k, v in fn(keys).items()})
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


@functools.lru_cache(maxsize=8)
def _jitted_features(enc):
    """One compiled feature pass per encoder (train and test scenes, both cameras share it)."""
    import jax

    return jax.jit(lambda p, x: enc.features(p, enc.preprocess(x)))


def encoder_features(enc, params, images: np.ndarray, batch: int = 256) -> np.ndarray:
    """Flattened patch features [N, tokens * D] of uint8 images [N, H, W, 3] (block depth - 2)."""

    fn = _jitted_features(enc)
    out = [np.asarray(fn(params, images[i:i + batch])) for i in range(0, len(images), batch)]
    feats = np.concatenate(out)
    return feats.reshape(len(feats), -1)


def pixel_features(images: np.ndarray, size: int = 24) -> np.ndarray:
    """The control without an encoder: uint8 images [N, H, W, 3] area-averaged to [N, size * size * 3] in [0, 1]
    (H and W multiples of `size`)."""
    n, h, w, c = images.shape
    if h % size or w % size:
        raise ValueError(f"pixel_features: image size {h}x{w} is not a multiple of {size}")
    x = images.reshape(n, size, h // size, size, w // size, c).astype(np.float32).mean((2, 4)) / 255.0
    return x.reshape(n, -1)


def _ridge(x: np.ndarray, y: np.ndarray, lam: float) -> np.ndarray:
    """Weights of ridge regression, in the dual when features outnumber samples."""
    n, d = x.shape
    if d > n:
        return x.T @ np.linalg.solve(x @ x.T + lam * np.eye(n), y)
    return np.linalg.solve(x.T @ x + lam * np.eye(d), x.T @ y)


def fit_probe(x_tr, y_tr, x_te, seed: int = 0) -> tuple[np.ndarray, float]:
    """(held-out predictions, chosen penalty): standardize on the training rows, choose the ridge penalty on a
    validation fifth of them by squared error, refit on all training rows."""
    mu, sd = x_tr.mean(0), x_tr.std(0) + 1e-6
    xs, xt = (x_tr - mu) / sd, (x_te - mu) / sd
    y_mu = y_tr.mean(0)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(xs))
    cut = len(xs) // 5
    va, fi = perm[:cut], perm[cut:]
    errs = [np.mean((xs[va] @ _ridge(xs[fi], y_tr[fi] - y_mu, lam) + y_mu - y_tr[va]) ** 2) for lam in LAMBDAS]
    lam = LAMBDAS[int(np.argmin(errs))]
    return xt @ _ridge(xs, y_tr - y_mu, lam) + y_mu, lam


def probe_targets(x_tr, lab_tr: dict, x_te, lab_te: dict, shuffle: bool = False, seed: int = 0) -> dict:
    """The three probes of the module docstring on one encoder's features of one camera."""
    rng = np.random.default_rng(seed)
    perm = lambda a: a[rng.permutation(len(a))] if shuffle else a
    out = {}
    vis_tr, vis_te = lab_tr["cube_visible"].astype(bool), lab_te["cube_visible"].astype(bool)
    pos_tr = perm(lab_tr["cube_pos"][vis_tr])
    pred, _ = fit_probe(x_tr[vis_tr], pos_tr, x_te[vis_te], seed)
    truth = lab_te["cube_pos"][vis_te]
    err = np.linalg.norm(pred - truth, axis=1)
    r2 = 1 - ((pred - truth) ** 2).sum(0) / ((truth - truth.mean(0)) ** 2).sum(0)
    out["cube_position"] = {"median_error_cm": float(np.median(err) * 100), "r2_xyz": r2.tolist(),
                            "test_scenes": int(vis_te.sum())}
    inside_tr = perm(lab_tr["cube_in_container"].astype(np.float64))
    score, _ = fit_probe(x_tr, inside_tr[:, None], x_te, seed)
    label = lab_te["cube_in_container"].astype(bool)
    out["cube_in_container"] = {"auc": float(auc(score[:, 0], label)),
                                "auc95": list(auc_interval(score[:, 0], label, seed)),
                                "positives": int(label.sum()), "test_scenes": int(len(label))}
    width_tr = perm(lab_tr["gripper_width"].astype(np.float64))
    pred, _ = fit_probe(x_tr, width_tr[:, None], x_te, seed)
    truth = lab_te["gripper_width"]
    out["gripper_width"] = {"r2": float(1 - ((pred[:, 0] - truth) ** 2).sum() / ((truth - truth.mean()) ** 2).sum()),
                            "median_error_mm": float(np.median(np.abs(pred[:, 0] - truth)) * 1000)}
    return out


def probe_encoders(encoders: dict, train: dict, test: dict, cameras=("third_person", "wrist"),
                   controls: bool = True) -> dict:
    """{encoder name: {camera: probes}} (and the shuffled-label control of each encoder's third-person probe).
    encoders: name -> (Encoder, params), or name -> a function of uint8 images [N, H, W, 3] -> features [N, F]
    (`pixel_features`)."""
    labels = ("cube_pos", "cube_in_container", "gripper_width", "cube_visible")
    lab_tr, lab_te = ({k: d[k] for k in labels} for d in (train, test))
    report = {}
    for name, features in encoders.items():
        featurize = features if callable(features) else functools.partial(encoder_features, *features)
        rows = {}
        for cam in cameras:
            x_tr, x_te = featurize(train[cam]), featurize(test[cam])
            rows[cam] = probe_targets(x_tr, lab_tr, x_te, lab_te)
            if controls and cam == cameras[0]:
                rows[f"{cam}_shuffled_labels"] = probe_targets(x_tr, lab_tr, x_te, lab_te, shuffle=True)
        report[name] = rows
    return report
