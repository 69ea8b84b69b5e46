"""NumPy-only runtime of an exported residual (no JAX import): what the robot PC's ROS node calls at 5 Hz.

    ctrl = ResidualController.load("exported/")                 # NumPy forward pass
    ctrl = ResidualController.load("exported/", backend="onnxruntime")   # the same through actor.onnx
    a_exec, info = ctrl(z, p, task, a0, stamp, encoder=spec_dict)
    a_exec, info = ctrl(z, p, task, a0, stamp, encoder=spec_dict, elapsed=t)   # policies with the time part

It computes delta = tanh(mean(features)), a = a0 + B * delta on the six Cartesian components (gripper from a0),
then S's Cartesian part (per-step bounds, workspace box around the measured TCP). On a NaN, a stale, repeated or
future time stamp, a shape mismatch, a task that is not one-hot, an encoder mismatch, or a residual output that is
not finite or outside S's bounds (corrupted or diverged weights) it returns a0 unchanged with the reason in info.
`load` refuses weights or normalization statistics that are not finite.
"""

from __future__ import annotations

import hashlib
import json
import numbers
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


def check_finite(weights: dict, normalizer: dict, where: str) -> None:
    """Refuse weights or normalization statistics with a NaN or inf (a corrupted or diverged run), or a negative
    variance: such a residual must never reach the robot."""
    for name, w in sorted(weights.items()):
        bad = int(np.size(w) - np.count_nonzero(np.isfinite(w)))
        if bad:
            raise ExportError(f"{where}: weight {name} has {bad} non-finite values (NaN or inf); expected all finite")
    for key in ("mean", "var"):
        v = np.asarray(normalizer[key], np.float64)
        if not np.all(np.isfinite(v)):
            raise ExportError(f"{where}: normalizer {key} has non-finite values; expected all finite")
    if np.any(np.asarray(normalizer["var"], np.float64) < 0):
        raise ExportError(f"{where}: normalizer var has negative values; expected all >= 0")


def _number(x) -> float | None:
    """x as a float if it is a real number (not a bool, not a string), else None."""
    if isinstance(x, bool) or not isinstance(x, (numbers.Real, np.ndarray)) or np.ndim(x) != 0:
        return None
    return float(x)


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
        weights = _read_safetensors(d / "actor.safetensors")
        check_finite(weights, manifest["normalizer"], str(d))
        return cls(manifest, weights, session)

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
        if encoder is not None and not isinstance(encoder, dict):
            return refuse(f"encoder must be the spec dict of the z's encoder (or None), got {encoder!r}")
        if self.encoder:
            keys = ("encoder", "weights_hash", "pooling", "preprocessing")
            if encoder is None or any(encoder.get(k) != self.encoder[k] for k in keys):
                return refuse(f"encoder mismatch: z from {encoder}, policy trained on "
                              f"{ {k: self.encoder[k] for k in keys} }")
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(p)) and np.all(np.isfinite(task))):
            return refuse("NaN or inf in the observation")
        if not (np.all((task == 0) | (task == 1)) and task.sum() == 1):
            return refuse(f"task must be one-hot (one 1, the rest 0), got {task.tolist()}")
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
        if now is not None and stamp - now > self.max_age:  # taken, it would make every real stamp look stale
            return refuse(f"time stamp {stamp} is {stamp - now:.3f} s after now {now} (at most {self.max_age} s)")
        clock = np.zeros(0)
        if self.time:
            t = _number(elapsed)
            if t is None or not np.isfinite(t) or t < 0:
                return refuse(f"this policy needs elapsed (s since the attempt began, a finite number >= 0), "
                              f"got {elapsed!r}")
            clock = np.array([t / self.episode_time])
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
        if not np.all(np.isfinite(delta)) or np.any(np.abs(delta) > 1.0 + 1e-6):
            return refuse(f"residual output {np.round(delta, 4).tolist()} is not finite or outside [-1, 1] "
                          f"(corrupted or diverged weights)")
        a_exec = self._constrain(cmd, p[12:15])
        why = self._outside_S(a_exec)
        if why:
            return refuse(why)
        return a_exec, {"used_residual": True, "reason": "", "delta": delta, "a_cmd": cmd}

    def _outside_S(self, a: np.ndarray) -> str:
        """Why the command `a` breaks S's per-step bounds ("" when it keeps them): the last check before the robot."""
        if not np.all(np.isfinite(a)):
            return f"command {a.tolist()} is not finite"
        s = self.m["S"]
        if s is None:
            return ""
        tol = 1e-9
        if np.any(np.abs(a[:3]) > s["max_translation"] + tol) or np.any(np.abs(a[3:6]) > s["max_rotation"] + tol):
            return (f"command {np.round(a, 5).tolist()} outside S's per-step bounds (translation "
                    f"{s['max_translation']} m, rotation {s['max_rotation']} rad)")
        return ""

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
