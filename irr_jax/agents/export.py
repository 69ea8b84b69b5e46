"""Export a trained residual for the physical controller: safetensors weights, ONNX actor, manifest.json.

    export_residual(sac, ts, "exported/", encoder_spec=spec)        # from a live ResidualSAC + TrainState
    export_checkpoint("runs/x/ckpt", "exported/", best=True)         # from a checkpoint (`irr-jax export`)

The directory holds
- `actor.safetensors`: the deterministic actor's layers (float32, flax names such as `mlp/dense_0/kernel`);
- `actor.onnx` (unless onnx=False): features [batch, F] raw, float32 -> `residual` [batch, 6] = B * tanh(mean),
  the running normalization folded in; made with jax2onnx from the same Flax module that trained;
- `manifest.json`: the feature layout and its normalization statistics, the encoder spec that produced z_t,
  B, S's Cartesian limits in their units, the control rate, chunking, which action components the residual
  touches, versions and SHA-256 of every file; `manifest.sha256` guards the manifest itself.
`irr_jax.runtime.ResidualController` runs it with NumPy only (or onnxruntime). Policies trained on privileged
simulator poses (`sim_only_features=True`) are refused: the robot has no such observation.

Nothing is written before every weight and normalizer statistic is checked finite; the files go to a temporary
folder beside `out_dir`, which `ResidualController.load` must accept (format, hashes, shapes) before it is renamed
to `out_dir`, so a failed export leaves nothing behind. An `out_dir` that exists and is not empty is refused unless
overwrite=True (then it is replaced whole, never mixed with the new files).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import shutil
import tempfile

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.agents.checkpoint import CheckpointError, Checkpoints
from irr_jax.agents.networks import Actor

FORMAT = "irr_jax.residual/1"


def _sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _flat(params: dict) -> dict[str, np.ndarray]:
    return {"/".join(str(getattr(k, "key", k)) for k in p): np.ascontiguousarray(np.asarray(v, np.float32))
            for p, v in jax.tree_util.tree_flatten_with_path(params)[0]}


def export_residual(sac, ts, out_dir, encoder_spec=None, constraints=None, onnx: bool = True,
                    overwrite: bool = False) -> pathlib.Path:
    """Write the residual of `sac` (a `ResidualSAC`) at training state `ts` to `out_dir`; returns it.

    encoder_spec: the `EmbeddingSpec` of the z_t the features start with (None only if there is no z_t).
    constraints: the `ConstraintConfig` of S on the robot (defaults to the env's).
    """
    if sac.c.sim_only_features:
        _refuse_sim_only()
    return export_policy(ts.actor, ts.normalizer.mean, ts.normalizer.var, sac.c, getattr(sac.env, "config", None),
                         out_dir, encoder_spec=encoder_spec, constraints=constraints, onnx=onnx, overwrite=overwrite)


def export_checkpoint(checkpoint_dir, out_dir, step: int | None = None, best: bool = False,
                      encoder_spec: dict | None = None, onnx: bool = True, overwrite: bool = False) -> pathlib.Path:
    """Export the policy of checkpoint `step` (newest by default; best-so-far with best=True) from its `policy`,
    `config` and `meta` items alone (no env or base policy is built). The encoder spec is the checkpoint's
    (`meta["encoder"]`) unless `encoder_spec` gives one."""
    refuse_existing(out_dir, overwrite)  # before the checkpoint is read
    policy, config, meta = Checkpoints(checkpoint_dir).restore_policy(step=step, best=best)
    if not config:
        raise CheckpointError(f"{checkpoint_dir}: the checkpoint has no config saved beside it")
    spec = encoder_spec if encoder_spec is not None else meta.get("encoder") or None
    norm = policy["normalizer"]
    return export_policy(policy["actor"], norm["mean"], norm["var"], config, meta.get("env_config") or None,
                         out_dir, encoder_spec=spec, onnx=onnx, overwrite=overwrite)


def _refuse_sim_only():
    raise ValueError("this residual was trained on privileged simulator poses (sim_only_features=True); "
                     "it cannot be exported to the robot")


def refuse_existing(out_dir, overwrite: bool) -> None:
    """Refuse an `out_dir` that exists and holds files (another export, or anything else) unless overwrite."""
    out = pathlib.Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} exists and is not a folder; expected a new or empty export folder")
    if not overwrite and out.is_dir() and any(out.iterdir()):
        raise ValueError(f"{out} already holds files; expected a new or empty export folder (or pass --overwrite)")


def export_policy(actor: dict, mean, var, config, env_config, out_dir, encoder_spec=None, constraints=None,
                  onnx: bool = True, overwrite: bool = False) -> pathlib.Path:
    """The export itself, from the policy's parts: actor variables {"params": ...}, normalizer mean/var [F],
    the run's `SACConfig` (or its dict), the env's `EnvConfig` (or its dict, or None)."""
    from irr_jax.runtime import ExportError, ResidualController, check_finite

    c = config if isinstance(config, dict) else dataclasses.asdict(config)
    if c["sim_only_features"]:
        _refuse_sim_only()
    env = env_config if isinstance(env_config, dict) or env_config is None else dataclasses.asdict(env_config)
    if constraints is None and env is not None:
        constraints = env.get("constraints")
    elif constraints is not None and not isinstance(constraints, dict):
        constraints = dataclasses.asdict(constraints)
    spec = encoder_spec if encoder_spec is None or isinstance(encoder_spec, dict) else dataclasses.asdict(encoder_spec)
    mean, var = np.asarray(mean, np.float32), np.asarray(var, np.float32)
    if mean.shape != var.shape or mean.ndim != 1:
        raise ValueError(f"normalizer mean {mean.shape} and var {var.shape} must both be [F]")
    fan_in = np.asarray(actor["params"]["mlp"]["dense_0"]["kernel"] if c["hidden"] else
                        actor["params"]["mlp"]["out"]["kernel"]).shape[0]
    if fan_in != mean.shape[0]:
        raise ValueError(f"actor input size {fan_in} differs from the normalizer's feature size {mean.shape[0]}")
    weights = _flat(actor["params"])
    check_finite(weights, {"mean": mean, "var": var}, "the policy to export")  # before anything is written
    out = pathlib.Path(out_dir)
    refuse_existing(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    tmp.chmod(0o755)  # mkdtemp's 0700 would follow the folder through the rename
    try:
        _write(tmp, weights, actor, mean, var, c, env, spec, constraints, onnx)
        ResidualController.load(tmp)  # the robot's own loader must accept it: format, hashes, shapes, finite
        if out.exists():
            old = out.with_name(f".{out.name}.old-{tmp.name.rsplit('-', 1)[-1]}")
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old)
        else:
            tmp.rename(out)
    except ExportError as e:
        raise ValueError(f"the export did not verify: {e}") from e
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return out


def _write(out: pathlib.Path, weights: dict, actor: dict, mean, var, c: dict, env, spec, constraints,
           onnx: bool) -> None:
    """Write the export's files into the (new, empty) folder `out`."""
    from safetensors.numpy import save_file

    save_file(weights, str(out / "actor.safetensors"))
    files = ["actor.safetensors"]
    res = c["residual"]
    scale = np.array([res["translation"]] * 3 + [res["rotation"]] * 3, np.float32)
    if onnx:
        write_onnx(actor, mean, var, tuple(c["hidden"]), bool(c["layer_norm"]), scale, out / "actor.onnx")
        files.append("actor.onnx")
    ctrl_dt = float(env["ctrl_dt"]) if env is not None else 0.2
    manifest = {
        "format": FORMAT,
        "features": {"parts": ["z", "proprio", "task"] + (["time"] if c.get("time_feature") else []) + ["a0"],
                     "note": "z omitted when encoder is null; time = seconds since the attempt began / episode_time_s"},
        "feature_dim": int(mean.shape[0]),
        "normalizer": {"mean": mean.tolist(), "var": var.tolist(), "eps": 1e-6},
        "encoder": spec,
        "actor": {"hidden": list(c["hidden"]), "layer_norm": bool(c["layer_norm"]), "activation": "relu",
                  "ln_eps": 1e-6, "output": "mean -> tanh"},
        "onnx": {"file": "actor.onnx", "input": "features [batch, feature_dim] raw float32",
                 "output": "residual [batch, 6] = B * tanh(mean), m and rad per control step"} if onnx else None,
        "residual": {"components": [0, 1, 2, 3, 4, 5], "gripper": "base policy",
                     "B": {"translation_m": res["translation"], "rotation_rad": res["rotation"]}},
        "S": constraints,
        "control": {"ctrl_dt_s": ctrl_dt, "chunk_execute": int(c["execute"]), "max_stamp_age_s": 2.0 * ctrl_dt,
                    "episode_time_s": float(env["episode_time"]) if env is not None else 60.0},
        "versions": {"irr_jax": _version(), "jax": jax.__version__},
        "files": {name: _sha256(out / name) for name in files},
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    (out / "manifest.sha256").write_text(_sha256(out / "manifest.json") + "\n")


def write_onnx(actor: dict, mean, var, hidden: tuple[int, ...], layer_norm: bool, scale: np.ndarray,
               path: pathlib.Path) -> None:
    """ONNX of features [batch, F] -> B * tanh(mean(normalize(features))) [batch, 6], via jax2onnx."""
    try:
        import onnx
        from jax2onnx import to_onnx
    except ImportError as e:
        raise ImportError("ONNX export needs the `export` extra: pip install 'irr_jax[export]' "
                          "(or export without it: --no-onnx, onnx=False)") from e
    module = Actor(6, hidden, layer_norm)
    consts = jax.tree.map(lambda v: jnp.asarray(np.asarray(v, np.float32)), actor)
    mean, std = jnp.asarray(mean), jnp.sqrt(jnp.asarray(var) + 1e-6)
    b = jnp.asarray(scale)

    def residual(features):
        m, _ = module.apply(consts, (features - mean) / std)
        return b * jnp.tanh(m)

    model = to_onnx(residual, [("batch", int(mean.shape[0]))], model_name="irr_residual_actor",
                    input_names=["features"], output_names=["residual"])
    onnx.save(model, str(path))


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("irr_jax")
    except PackageNotFoundError:
        return "unknown"
