"""Which base policy pi_0 a residual run stands on, as a record a checkpoint keeps and a later command rebuilds.

Two kinds: the scripted `imperfect` base (privileged poses with injected errors: the paper's 56 % regime, fast) and
a `visual` base (an imitation-trained `VisualPolicy` checkpoint that acts from the camera image(s), proprioception
and the task: the seed's faithful setting, where phi is that policy's own frozen encoder). A visual base needs the
env to render its view(s) at its encoder's resolution every step; `BaseChoice.env_overrides` says so, and
`merge_env_overrides` joins that with what a reward or the residual's features need, refusing a conflict.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Callable

from irr_jax.policies.scripted import imperfect_policy

BASE_KINDS = ("imperfect", "visual")
SHIPPED = "assets/policies/visual_pi0_dagger"  # how a record names the default checkpoint (`default_checkpoint()`)


@dataclasses.dataclass(frozen=True)
class BaseChoice:
    kind: str  # one of BASE_KINDS
    policy: Callable  # (obs, rng) -> chunk [H, 7]
    env_overrides: dict  # EnvConfig fields the policy needs ({} for the scripted base)
    record: dict  # what a checkpoint's meta keeps: kind, and for a visual base its checkpoint and weights hash

    @property
    def description(self) -> str:
        """The combined controller's name in reports."""
        if self.kind == "imperfect":
            return "imperfect scripted base"
        return f"visual pi_0 base ({self.record['checkpoint']})"


def load_base(kind: str = "imperfect", checkpoint: str | pathlib.Path | None = None) -> BaseChoice:
    """The base policy of `kind`; `checkpoint` is a visual policy directory (default: the shipped
    `assets/policies/visual_pi0`). Raises ValueError for an unknown kind or a checkpoint given to the scripted base,
    FileNotFoundError for a missing checkpoint."""
    if kind not in BASE_KINDS:
        raise ValueError(f"base policy must be one of {BASE_KINDS}, got {kind!r}")
    if kind == "imperfect":
        if checkpoint is not None:
            raise ValueError(f"the imperfect scripted base takes no checkpoint (got {checkpoint}); pass the visual "
                             "base for a policy directory")
        return BaseChoice("imperfect", imperfect_policy, {}, {"kind": "imperfect"})
    from irr_jax.policies.visual import VisualPolicy, default_checkpoint

    path = pathlib.Path(checkpoint) if checkpoint is not None else default_checkpoint()
    policy = VisualPolicy.load(path)
    record = {"kind": "visual", "checkpoint": str(checkpoint) if checkpoint is not None else SHIPPED,
              "weights_sha256": policy.meta.get("weights_sha256")}
    return BaseChoice("visual", policy, dict(policy.env_overrides), record)


def base_from_record(record, checkpoint_dir=None) -> BaseChoice:
    """Rebuild the base a checkpoint's meta names (older runs stored the string "imperfect_policy"). A visual base's
    weights must hash as they did when the residual trained on them: a different pi_0 under the same residual is
    refused. The shipped default is found where the package keeps it (a checkout's assets/ or an installed
    wheel's), whatever the working directory; another checkpoint where its recorded path exists from here, else at
    its path relative to `checkpoint_dir` (the record's "from_checkpoint")."""
    if record in (None, "imperfect_policy") or (isinstance(record, dict) and record.get("kind") == "imperfect"):
        return load_base("imperfect")
    if not isinstance(record, dict) or record.get("kind") != "visual":
        raise ValueError(f"unknown base-policy record {record!r}")
    path = pathlib.Path(record["checkpoint"])
    rel = record.get("from_checkpoint")
    if not path.exists() and rel is not None and checkpoint_dir is not None \
            and (pathlib.Path(checkpoint_dir) / rel).exists():
        path = pathlib.Path(checkpoint_dir) / rel
    if record["checkpoint"] == SHIPPED and not path.exists():
        path = None  # load_base's default: the shipped checkpoint
    base = load_base("visual", path)
    want, got = record.get("weights_sha256"), base.record.get("weights_sha256")
    if want and got != want:
        raise ValueError(f"the visual base {record['checkpoint']} has weights {got}, but the residual was trained on "
                         f"{want}")
    return base


def merge_env_overrides(base: dict, other: dict, what: str) -> dict:
    """The env fields that serve both the base policy (`base`) and a consumer (`other`: a reward or the features,
    named `what` in errors). A rendering base already puts its third-person image in every observation, so an
    on-demand camera (`camera=True`) of the same view and size is covered by it; a different size or view is
    refused, since one image per step serves both."""
    if not base:
        return dict(other)
    if not other:
        return dict(base)
    size = other.get("render_size", base["render_size"])
    if size != base["render_size"]:
        raise ValueError(f"{what} needs {size} px images, but the visual base renders at {base['render_size']} px: "
                         "use an encoder of the base's resolution")
    camera = other.get("render_camera", "third_person")
    if camera != "third_person":
        raise ValueError(f"{what} needs the {camera} camera's frames, but the visual base's observation image is the "
                         "third-person view: use a third-person bank")
    merged = dict(base)
    merged.update({k: v for k, v in other.items() if k not in ("camera", "render", "render_camera")})
    return merged


def shared_encoder_pass(base, phi, pooling: str):
    """The base's query and z_t from one encoder pass (`VisualPolicy.chunk_and_embedding`) where phi is the visual
    base's own encoder: the same weights, preprocessing and image size (equal `EmbeddingSpec`s) and a pooling of
    the patch features; None where they differ (phi from another policy, the scripted base, "cls")."""
    policy = base.policy
    if base.kind != "visual" or pooling == "cls" or policy.embedding_spec(pooling) != phi.embedding_spec(pooling):
        return None
    return lambda obs, rng: policy.chunk_and_embedding(obs, rng, pooling)
