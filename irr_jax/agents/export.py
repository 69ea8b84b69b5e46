"""Export a trained residual for the physical controller: safetensors weights + manifest.json.

The directory holds `actor.safetensors` (the deterministic actor's layers, float32) and `manifest.json`: the
feature layout and its normalization statistics, the encoder spec that produced z_t, B, S's Cartesian limits in
their units, the control rate, chunking, which action components the residual touches, versions and SHA-256 of
every file. `irr_jax.agents.runtime.ResidualController` runs it with NumPy only. Policies trained on privileged
simulator poses (`sim_only_features=True`) are refused: the robot has no such observation.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib

import jax
import numpy as np

FORMAT = "irr_jax.residual/1"


def _sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def export_residual(sac, ts, out_dir, encoder_spec=None, constraints=None) -> pathlib.Path:
    """Write the residual of `sac` (a `ResidualSAC`) at training state `ts` to `out_dir`; returns it.

    encoder_spec: the `EmbeddingSpec` of the z_t the features start with (None only if there is no z_t).
    constraints: the `ConstraintConfig` of S on the robot (defaults to the env's).
    """
    from safetensors.numpy import save_file

    c = sac.c
    if c.sim_only_features:
        raise ValueError("this residual was trained on privileged simulator poses (sim_only_features=True); "
                         "it cannot be exported to the robot")
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    flat = {"/".join(str(getattr(k, "key", k)) for k in p): np.ascontiguousarray(np.asarray(v, np.float32))
            for p, v in jax.tree_util.tree_flatten_with_path(ts.actor["params"])[0]}
    save_file(flat, str(out / "actor.safetensors"))
    env_cfg = getattr(sac.env, "config", None)
    constraints = constraints if constraints is not None else getattr(env_cfg, "constraints", None)
    manifest = {
        "format": FORMAT,
        "features": {"parts": ["z", "proprio", "task", "a0"], "note": "z omitted when encoder is null"},
        "feature_dim": int(ts.normalizer.mean.shape[0]),
        "normalizer": {"mean": np.asarray(ts.normalizer.mean).tolist(), "var": np.asarray(ts.normalizer.var).tolist()},
        "encoder": dataclasses.asdict(encoder_spec) if encoder_spec is not None else None,
        "actor": {"hidden": list(c.hidden), "layer_norm": c.layer_norm, "activation": "relu", "ln_eps": 1e-6,
                  "output": "mean -> tanh"},
        "residual": {"components": [0, 1, 2, 3, 4, 5], "gripper": "base policy",
                     "B": {"translation_m": c.residual.translation, "rotation_rad": c.residual.rotation}},
        "S": dataclasses.asdict(constraints) if constraints is not None else None,
        "control": {"ctrl_dt_s": float(getattr(env_cfg, "ctrl_dt", 0.2)), "chunk_execute": c.execute,
                    "max_stamp_age_s": 2.0 * float(getattr(env_cfg, "ctrl_dt", 0.2))},
        "versions": {"irr_jax": _version(), "jax": jax.__version__},
        "files": {"actor.safetensors": _sha256(out / "actor.safetensors")},
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    (out / "manifest.sha256").write_text(_sha256(out / "manifest.json") + "\n")
    return out


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("irr_jax")
    except PackageNotFoundError:
        return "unknown"
