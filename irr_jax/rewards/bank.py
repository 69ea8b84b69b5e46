"""Task-conditioned reference banks (paper eq. 2) with the metadata that makes queries checkable.

A `ReferenceBank` holds, per task id g, the embeddings of successful demonstration endpoints Z+_g, padded to
a common N_max with a validity mask: `embeddings` [T, N_max, d], `mask` [T, N_max]. The task id of an attempt
selects its bank, so an endpoint valid for one task never rewards another. `EmbeddingSpec` records how the
embeddings were made (encoder, weights hash, pooling, preprocessing, image size, eps); querying with
embeddings of another spec is an error.

Files: `<path>.safetensors` (arrays) + `<path>.json` (spec, episode and session ids, tau and eta per task, and
`weights_sha256`, the arrays file's SHA-256, checked on load as a visual policy's weights are: a garbled or
truncated bank is refused with one line; banks written before the hash existed load unchecked).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.encoders.embedding import EmbeddingSpec
from irr_jax.rewards.knn import knn_distance, score
from irr_jax.rewards.proprio_gate import ProprioGate


@dataclasses.dataclass(frozen=True)
class ReferenceBank:
    embeddings: np.ndarray  # [T, N_max, d] float32
    mask: np.ndarray  # [T, N_max] bool
    spec: EmbeddingSpec
    episode_ids: tuple[tuple[str, ...], ...]  # per task, per valid row
    session_ids: tuple[tuple[str, ...], ...]
    tau: tuple[float, ...] | None = None  # per task, fixed before learning (see calibration.select_tau)
    eta: tuple[float, ...] | None = None  # per task, eq. 6's threshold (see calibration.threshold_*), if chosen
    proprio_gate: ProprioGate | None = None  # per task, p_t ranges of the successful windows (q_T = 0 outside)
    stillness: tuple[float, ...] | None = None  # per task, the most a window may move in phi (q_T = 0 above;
    #                                             irr_jax.rewards.stillness); NaN: a task without references

    @staticmethod
    def from_endpoints(embeddings, task_ids, episode_ids, session_ids, spec: EmbeddingSpec,
                       num_tasks: int) -> ReferenceBank:
        """Build from successful endpoint embeddings [n, d] with their task ids [n] and episode/session ids."""
        z = np.asarray(embeddings, np.float32)
        t = np.asarray(task_ids)
        if z.ndim != 2 or z.shape[0] == 0:
            raise ValueError(f"embeddings must be a non-empty [n, d] array, got shape {z.shape}")
        if spec.dim and z.shape[1] != spec.dim:
            raise ValueError(f"embeddings have d={z.shape[1]}, spec says dim={spec.dim}")
        if not (len(t) == len(episode_ids) == len(session_ids) == z.shape[0]):
            raise ValueError("embeddings, task_ids, episode_ids and session_ids must have the same length")
        if t.min() < 0 or t.max() >= num_tasks:
            raise ValueError(f"task ids must be in [0, {num_tasks}), got range {t.min()}..{t.max()}")
        if not np.all(np.isfinite(z)):
            raise ValueError("bank embeddings contain NaN or inf")
        if len(set(episode_ids)) != len(episode_ids):
            raise ValueError("an episode id appears twice: one endpoint per demonstration episode")
        counts = np.bincount(t, minlength=num_tasks)
        n_max = int(counts.max())
        emb = np.zeros((num_tasks, n_max, z.shape[1]), np.float32)
        mask = np.zeros((num_tasks, n_max), bool)
        eps, sess = [], []
        for g in range(num_tasks):
            rows = np.where(t == g)[0]
            emb[g, :len(rows)] = z[rows]
            mask[g, :len(rows)] = True
            eps.append(tuple(str(episode_ids[i]) for i in rows))
            sess.append(tuple(str(session_ids[i]) for i in rows))
        return ReferenceBank(emb, mask, dataclasses.replace(spec, dim=z.shape[1]), tuple(eps), tuple(sess))

    @property
    def num_tasks(self) -> int:
        return self.embeddings.shape[0]

    def size(self, task: int) -> int:
        return int(self.mask[task].sum())

    def task_bank(self, task: int) -> tuple[jax.Array, jax.Array]:
        """(bank [N_max, d], mask [N_max]) of one task; raises for an empty or unknown task."""
        if not 0 <= task < self.num_tasks:
            raise ValueError(f"task id {task} not in bank (tasks 0..{self.num_tasks - 1})")
        if self.size(task) == 0:
            raise ValueError(f"the bank of task {task} is empty")
        return jnp.asarray(self.embeddings[task]), jnp.asarray(self.mask[task])

    def distance(self, z: jax.Array, task: int, k: int, spec: EmbeddingSpec) -> jax.Array:
        """Eq. 3 against task `task`'s bank, after checking the query's embedding spec."""
        self.spec.check_matches(spec)
        bank, mask = self.task_bank(task)
        return knn_distance(z, bank, k, mask)

    def score(self, z: jax.Array, task: int, k: int, spec: EmbeddingSpec, tau: float | None = None) -> jax.Array:
        """Eq. 4 with tau from the argument or, if None, the bank's recorded tau of that task."""
        if tau is None:
            if self.tau is None:
                raise ValueError("no tau given and none recorded in the bank (see calibration.select_tau)")
            tau = self.tau[task]
        return score(self.distance(z, task, k, spec), tau)

    def with_tau(self, tau) -> ReferenceBank:
        tau = tuple(float(t) for t in np.atleast_1d(tau))
        if len(tau) != self.num_tasks or min(tau) <= 0:
            raise ValueError(f"need one tau > 0 per task ({self.num_tasks}), got {tau}")
        return dataclasses.replace(self, tau=tau)

    def with_eta(self, eta) -> ReferenceBank:
        eta = tuple(float(t) for t in np.atleast_1d(eta))
        if len(eta) != self.num_tasks or not all(0 <= t <= 1 for t in eta):
            raise ValueError(f"need one eta in [0, 1] per task ({self.num_tasks}), got {eta}")
        return dataclasses.replace(self, eta=eta)

    def with_proprio_gate(self, gate: ProprioGate | None) -> ReferenceBank:
        if gate is not None and len(gate.low) != self.num_tasks:
            raise ValueError(f"the proprio gate has ranges for {len(gate.low)} tasks, the bank {self.num_tasks}")
        return dataclasses.replace(self, proprio_gate=gate)

    def with_stillness(self, delta) -> ReferenceBank:
        if delta is not None:
            delta = tuple(float(d) for d in np.atleast_1d(delta))
            if len(delta) != self.num_tasks or any(d < 0 for d in delta if not np.isnan(d)):
                raise ValueError(f"need one stillness limit >= 0 (or NaN) per task ({self.num_tasks}), got {delta}")
        return dataclasses.replace(self, stillness=delta)

    def save(self, path: str | pathlib.Path) -> None:
        from safetensors.numpy import save_file

        path = pathlib.Path(path)
        save_file({"embeddings": self.embeddings, "mask": self.mask.astype(np.uint8)},
                  str(path.with_suffix(".safetensors")))
        meta = {"spec": dataclasses.asdict(self.spec), "episode_ids": self.episode_ids,
                "session_ids": self.session_ids, "tau": self.tau, "eta": self.eta, "format": "irr_jax.ReferenceBank/1"}
        if self.proprio_gate is not None:  # optional key: banks without it load as before
            meta["proprio_gate"] = self.proprio_gate.to_json()
        if self.stillness is not None:  # optional key, likewise (NaN written as null)
            meta["stillness"] = [None if np.isnan(d) else d for d in self.stillness]
        meta["weights_sha256"] = hashlib.sha256(path.with_suffix(".safetensors").read_bytes()).hexdigest()
        path.with_suffix(".json").write_text(json.dumps(meta, indent=1))

    @staticmethod
    def load(path: str | pathlib.Path) -> ReferenceBank:
        from safetensors.numpy import load_file

        path = pathlib.Path(path)
        for p in (path.with_suffix(".safetensors"), path.with_suffix(".json")):
            if not p.exists():
                raise FileNotFoundError(f"reference bank file {p} not found")
        arrays_path = path.with_suffix(".safetensors")
        try:
            meta = json.loads(path.with_suffix(".json").read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{path.with_suffix('.json')}: not valid JSON ({e}); expected a bank's metadata") from e
        if not isinstance(meta, dict) or meta.get("format") != "irr_jax.ReferenceBank/1":
            got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
            raise ValueError(f"{path}: not an irr_jax reference bank (format {got!r})")
        want = meta.get("weights_sha256")
        if want is not None:
            digest = hashlib.sha256(arrays_path.read_bytes()).hexdigest()
            if digest != want:
                raise ValueError(f"{arrays_path}: SHA-256 {digest[:12]}... differs from the bank's {want[:12]}... "
                                 f"(edited or truncated)")
        try:
            arrays = load_file(str(arrays_path))
        except Exception as e:  # safetensors raises its own SafetensorError on a truncated or garbled file
            raise ValueError(f"{arrays_path}: unreadable ({type(e).__name__}: {e}); expected a bank's arrays") from e
        if set(arrays) != {"embeddings", "mask"}:
            raise ValueError(f"{arrays_path}: arrays {sorted(arrays)}, expected ['embeddings', 'mask']")
        emb, mask = arrays["embeddings"], arrays["mask"].astype(bool)
        if emb.shape[:2] != mask.shape:
            raise ValueError(f"{path}: embeddings {emb.shape} and mask {mask.shape} disagree")
        tau = tuple(meta["tau"]) if meta.get("tau") is not None else None
        eta = tuple(meta["eta"]) if meta.get("eta") is not None else None
        gate = ProprioGate.from_json(meta["proprio_gate"]) if meta.get("proprio_gate") is not None else None
        bank = ReferenceBank(emb, mask, EmbeddingSpec(**meta["spec"]),
                             tuple(tuple(e) for e in meta["episode_ids"]),
                             tuple(tuple(s) for s in meta["session_ids"]), tau, eta)
        still = meta.get("stillness")
        return bank.with_proprio_gate(gate).with_stillness(
            None if still is None else [float("nan") if d is None else d for d in still])


def split_episodes(episode_ids, session_ids, fractions=(0.6, 0.2, 0.2), by: str = "session",
                   seed: int = 0) -> dict[str, np.ndarray]:
    """Train / calibration / test index arrays, grouped by collection session (default) or by episode.

    Groups (sessions or episodes) are shuffled with `seed` and assigned whole to a split, so no episode
    (and with by="session" no session) appears in two splits.
    """
    if by not in ("session", "episode"):
        raise ValueError(f"by must be 'session' or 'episode', got {by!r}")
    if len(fractions) != 3 or abs(sum(fractions) - 1) > 1e-6 or min(fractions) < 0:
        raise ValueError(f"fractions must be 3 non-negative numbers summing to 1, got {fractions}")
    keys = np.asarray(session_ids if by == "session" else episode_ids).astype(str)
    groups = np.unique(keys)
    np.random.default_rng(seed).shuffle(groups)
    cuts = np.round(np.cumsum(fractions) * len(groups)).astype(int)
    parts = np.split(groups, cuts[:2])
    out = {name: np.where(np.isin(keys, part))[0] for name, part in zip(("train", "calibration", "test"), parts,
                                                                       strict=True)}
    check_disjoint(out, episode_ids)
    return out


def check_disjoint(splits: dict[str, np.ndarray], episode_ids) -> None:
    """Raise ValueError if any episode id appears in two splits."""
    eps = np.asarray(episode_ids).astype(str)
    seen: dict[str, str] = {}
    for name, idx in splits.items():
        for e in set(eps[np.asarray(idx, int)]):
            if e in seen and seen[e] != name:
                raise ValueError(f"episode {e!r} is in both the {seen[e]!r} and {name!r} splits")
            seen[e] = name
