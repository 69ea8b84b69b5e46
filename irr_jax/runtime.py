"""NumPy-only runtime of an exported residual (no JAX import): what the robot PC's ROS node calls at 5 Hz.

    ctrl = ResidualController.load("exported/")                 # NumPy forward pass
    ctrl = ResidualController.load("exported/", backend="onnxruntime")   # the same through actor.onnx
    a_exec, info = ctrl(z, p, task, a0, stamp, encoder=spec_dict)
    a_exec, info = ctrl(z, p, task, a0, stamp, encoder=spec_dict, elapsed=t)   # policies with the time part

It computes delta = tanh(mean(features)), a = a0 + B * delta on the six Cartesian components (gripper from a0),
then S's Cartesian part (per-step bounds, workspace box around the measured TCP). On a NaN, a stale or repeated
time stamp, a shape mismatch or an encoder mismatch it returns a0 unchanged with the reason in info.
"""

from __future__ import annotations

import hashlib
import json
import pathlib

import numpy as np

FORMAT = "irr_jax.residual/1"
PROPRIO, TASK, ACTION = 20, 4, 7


class ExportError(ValueError):
    pass


def _read_safetensors(path: pathlib.Path) -> dict[str, np.ndarray]:
    """Minimal safetensors reader (float32 only), so the runtime needs nothing but NumPy."""
    raw = path.read_bytes()
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8:8 + n])
    out = {}
    for name, meta in header.items():
        if name == "__metadata__":
            continue
        if meta["dtype"] != "F32":
            raise ExportError(f"{path}: tensor {name} has dtype {meta['dtype']}, expected F32")
        a, b = meta["data_offsets"]
        out[name] = np.frombuffer(raw[8 + n + a: 8 + n + b], np.float32).reshape(meta["shape"])
    return out


class ResidualController:
    def __init__(self, manifest: dict, weights: dict[str, np.ndarray], session=None):
        self.m = manifest
        self.session = session  # an onnxruntime.InferenceSession of actor.onnx, or None for NumPy
        self.w = weights
        self.mean = np.asarray(manifest["normalizer"]["mean"], np.float64)
        self.var = np.asarray(manifest["normalizer"]["var"], np.float64)
        b = manifest["residual"]["B"]
        self.B = np.array([b["translation_m"]] * 3 + [b["rotation_rad"]] * 3)
        self.encoder = manifest["encoder"]
        self.z_dim = int(self.encoder["dim"]) if self.encoder else 0
        self.max_age = float(manifest["control"]["max_stamp_age_s"])
        self.last_stamp: float | None = None
        n_hidden = len(manifest["actor"]["hidden"])
        self.layers = [(weights[f"mlp/dense_{i}/kernel"], weights[f"mlp/dense_{i}/bias"],
                        weights.get(f"mlp/norm_{i}/scale"), weights.get(f"mlp/norm_{i}/bias")) for i in range(n_hidden)]
        self.out = (weights["mlp/out/kernel"], weights["mlp/out/bias"])
        self.time = "time" in manifest["features"]["parts"]
        self.episode_time = float(manifest["control"].get("episode_time_s", 60.0))
        want = self.z_dim + PROPRIO + TASK + int(self.time) + ACTION
        if self.layers[0][0].shape[0] != self.mean.shape[0] or self.mean.shape[0] != want:
            raise ExportError(f"actor input {self.layers[0][0].shape[0]} and feature_dim {self.mean.shape[0]} must "
                              f"equal z ({self.z_dim}) + proprio ({PROPRIO}) + task ({TASK}) + time "
                              f"({int(self.time)}) + a0 ({ACTION}) = {want}")

    @classmethod
    def load(cls, directory, backend: str = "numpy") -> ResidualController:
        """Validate format, manifest hash and file hashes; backend "numpy" or "onnxruntime" (needs actor.onnx)."""
        if backend not in ("numpy", "onnxruntime"):
            raise ExportError(f"backend must be 'numpy' or 'onnxruntime', got {backend!r}")
        d = pathlib.Path(directory)
        mpath = d / "manifest.json"
        if not mpath.exists():
            raise ExportError(f"{d}: no manifest.json")
        text = mpath.read_bytes()
        sig = d / "manifest.sha256"
        if not sig.exists() or sig.read_text().strip() != hashlib.sha256(text).hexdigest():
            raise ExportError(f"{mpath}: its hash does not match manifest.sha256 (edited or truncated)")
        manifest = json.loads(text)
        if manifest.get("format") != FORMAT:
            raise ExportError(f"{mpath}: format {manifest.get('format')!r}, expected {FORMAT!r}")
        for name, digest in manifest["files"].items():
            f = d / name
            if not f.exists() or hashlib.sha256(f.read_bytes()).hexdigest() != digest:
                raise ExportError(f"{f}: missing or its SHA-256 differs from the manifest")
        session = None
        if backend == "onnxruntime":
            if "actor.onnx" not in manifest["files"]:
                raise ExportError(f"{d}: exported without actor.onnx; load it with backend='numpy'")
            import onnxruntime

            session = onnxruntime.InferenceSession(str(d / "actor.onnx"), providers=["CPUExecutionProvider"])
        return cls(manifest, _read_safetensors(d / "actor.safetensors"), session)

    def delta(self, features: np.ndarray) -> np.ndarray:
        """The deterministic residual tanh(mean) in [-1, 1]^6 for a raw feature vector."""
        x = (np.asarray(features, np.float64) - self.mean) / np.sqrt(self.var + 1e-6)
        for k, b, s, c in self.layers:
            x = x @ k + b
            if s is not None:
                mu, v = x.mean(-1, keepdims=True), x.var(-1, keepdims=True)
                x = (x - mu) / np.sqrt(v + 1e-6) * s + c
            x = np.maximum(x, 0.0)
        y = x @ self.out[0] + self.out[1]
        return np.tanh(y[..., :6])

    def __call__(self, z, p, task, a0, stamp: float, encoder: dict | None = None, now: float | None = None,
                 elapsed: float | None = None):
        """elapsed: seconds since the attempt began (required when the manifest's features have "time")."""
        a0 = np.asarray(a0, np.float64)
        refuse = lambda why: (a0.copy(), {"used_residual": False, "reason": why})
        if a0.shape != (ACTION,) or not np.all(np.isfinite(a0)):
            raise ExportError(f"a0 must be a finite [{ACTION}] vector, got {a0.shape}")  # no safe fallback
        p, task = np.asarray(p, np.float64), np.asarray(task, np.float64)
        z = np.zeros(0) if z is None else np.asarray(z, np.float64)
        if p.shape != (PROPRIO,) or task.shape != (TASK,) or z.shape != (self.z_dim,):
            return refuse(f"shape: z {z.shape} (want ({self.z_dim},)), p {p.shape} (want ({PROPRIO},)), "
                          f"task {task.shape} (want ({TASK},))")
        if self.encoder:
            keys = ("encoder", "weights_hash", "pooling", "preprocessing")
            if encoder is None or any(encoder.get(k) != self.encoder[k] for k in keys):
                return refuse(f"encoder mismatch: z from {encoder}, policy trained on "
                              f"{ {k: self.encoder[k] for k in keys} }")
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(p)) and np.all(np.isfinite(task))):
            return refuse("NaN or inf in the observation")
        try:
            stamp = float(stamp)
            now = None if now is None else float(now)
        except (TypeError, ValueError):
            return refuse(f"time stamp must be a number (s), got stamp={stamp!r}, now={now!r}")
        # NaN compares false both ways, so it would pass both staleness tests below: refuse it first.
        if not np.isfinite(stamp) or (now is not None and not np.isfinite(now)):
            return refuse(f"non-finite time: stamp {stamp}, now {now} (both must be finite seconds)")
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return refuse(f"stale observation: stamp {stamp} not after the previous {self.last_stamp}")
        if now is not None and now - stamp > self.max_age:
            return refuse(f"stale observation: {now - stamp:.3f} s old (limit {self.max_age} s)")
        clock = np.zeros(0)
        if self.time:
            if elapsed is None or not np.isfinite(elapsed) or elapsed < 0:
                return refuse(f"this policy needs elapsed (s since the attempt began, finite, >= 0), got {elapsed}")
            clock = np.array([elapsed / self.episode_time])
        self.last_stamp = stamp
        features = np.concatenate([z, p, task, clock, a0])
        cmd = a0.copy()
        if self.session is None:
            delta = self.delta(features)
            cmd[:6] += self.B * delta
        else:
            step = self.session.run(None, {"features": features[None].astype(np.float32)})[0][0]
            delta = step / self.B
            cmd[:6] += step
        return self._constrain(cmd, p[12:15]), {"used_residual": True, "reason": "", "delta": delta, "a_cmd": cmd}

    def _constrain(self, a: np.ndarray, tcp: np.ndarray) -> np.ndarray:
        """S's Cartesian part: per-step bounds, then the workspace box around the measured TCP, then the per-step
        bound again: a TCP measured outside the box (never in the simulator, whose target stays inside) is moved
        back towards it at most max_translation per step, not in one jump."""
        s = self.m["S"]
        if s is None:
            return a
        out = a.copy()
        out[:3] = np.clip(out[:3], -s["max_translation"], s["max_translation"])
        out[3:6] = np.clip(out[3:6], -s["max_rotation"], s["max_rotation"])
        out[:3] = np.clip(tcp + out[:3], s["workspace_low"], s["workspace_high"]) - tcp
        out[:3] = np.clip(out[:3], -s["max_translation"], s["max_translation"])
        out[6] = np.clip(out[6], -1.0, 1.0)
        return out
