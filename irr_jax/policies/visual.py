"""The imitation-trained visual base policy pi_0 of the simulated cell, OFT-style, and its frozen encoder phi.

    policy = VisualPolicy.load("assets/policies/visual_pi0")   # the shipped checkpoint, or a run's OUT/policy
    chunk = policy(obs, rng)            # obs: image uint8 [H, W, 3], proprio [20], task [4] -> chunk [5, 7]
    z = policy.embed(images)            # eq. 1 with phi = the policy's own encoder (frozen), pooling "mean"
    spec = policy.embedding_spec()      # what a reference bank built with phi records

The image goes through an `irr_jax.encoders` ViT (default `vit_cell96_p12_small`: the same `features`, `embed` and
poolings as OpenVLA's encoder port), whose patch features at block depth - 2 (OpenVLA's feature definition) are
reduced per token and flattened, and summarized by spatial-softmax keypoints (where on the patch grid each learned
feature is: the robomimic / diffusion-policy way to make positions easy to read off; optionally also over a
convolutional stem's finer map). Perception: an MLP on those features, p_t and the task predicts the goal offsets
(where the demonstration's grasp and release happen relative to the TCP, and the grasp's yaw: labels the demos
carry in hindsight, `irr_jax.imitation.train.goal_offset_targets`); with `relative_perception` it reads, of p_t,
only what does not locate the arm (the TCP's orientation, the gripper width); with `world_goals` it predicts the
grasp and release points in the robot's frame and the offsets follow from p_t's TCP pose. Control: an MLP on the
predicted offsets (no gradient back into perception), p_t (with `relative_control` only its TCP height and gripper
width) and the task predicts a chunk of `horizon` actions in parallel (normalized; L1 regression). The rollout
executes 2 of the 5 (`irr_jax.envs.rollout`). The policy is a pure function of what a robot has: it reads obs["image"],
obs["proprio"] and obs["task"] (and obs["wrist_image"] with `VisualPolicyConfig.wrist`), never obs["privileged"].

With `wrist=True` a second view, the wrist camera bolted to the gripper (OFT's usual second camera; the seed's cell
has the third-person camera only), goes through the same encoder (shared weights, as OFT shares its backbone over
views) and its own token reduction and keypoints; perception reads both views' features.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.encoders import EmbeddingSpec, create, params_hash
from irr_jax.encoders.loading import load_native_like, read_weights_meta, save_native
from irr_jax.envs import kinematics as kin

FORMAT = "irr_jax.visual_policy/1"


def default_checkpoint() -> pathlib.Path:
    """The shipped checkpoint, `assets/policies/visual_pi0_dagger` (the DAgger pi_0, made by the commands of its
    README and `irr-jax ship-policy`; the first pi_0, `visual_pi0`, stays beside it)."""
    from irr_jax.envs.assets import ASSET_DIR

    return ASSET_DIR.parent / "policies" / "visual_pi0_dagger"


@dataclasses.dataclass(frozen=True)
class VisualPolicyConfig:
    encoder: str = "vit_cell96_p12_small"  # an `irr_jax.encoders` preset
    token_dim: int = 16  # each patch token reduced to this many channels, flattened (0: none, keypoints only)
    keypoints: int = 32  # spatial-softmax keypoints over the patch grid (expected x, y in [-1, 1]); 0: none
    stem_keypoints: int = 0  # spatial-softmax keypoints over the encoder's convolutional stem map (a finer grid)
    goal_offsets: bool = True  # also predict where the grasp and the release happen, relative to the TCP, and the
    #                            grasp's yaw (the demos label them in hindsight: no privileged state)
    act_on_offsets: bool = True  # the chunk MLP reads the predicted offsets (not the image features), proprio and
    #                              task: perception (trained by the offsets' L1) and control (by the actions') apart
    relative_control: bool = False  # with act_on_offsets: of p_t, the control MLP reads only CONTROL_PROPRIO
    relative_perception: bool = False  # the goal-offset MLP reads, of p_t, only PERCEPTION_PROPRIO (the TCP's
    #                                    orientation, the gripper width): not where the arm is (nor how high: in the
    #                                    demos a low TCP means "at the cube"), so it must read the offsets off the
    #                                    images instead of recalling the demos' path
    world_goals: bool = False  # perception predicts where the grasp and the release happen in the robot's frame
    #                            (static before the grasp) and the offsets follow exactly from p_t's TCP pose: its
    #                            errors cannot shrink with the gap (the demos' path makes "near the cube" a prior)
    wrist: bool = False  # also the wrist camera's image (obs["wrist_image"]), through the same encoder
    velocity_input: bool = True  # False: p_t's joint velocities are held at their training mean (no input): an
    #                              imitation policy that sees qdot learns to continue the motion it is in (the
    #                              "copycat" shortcut) instead of acting on where the cube is
    proprio_embed: int = 64
    hidden: tuple[int, ...] = (512, 512)
    horizon: int = 5  # actions predicted per query (OFT: 5, of which the rollout executes 2)
    action_dim: int = 7
    proprio_dim: int = 20
    task_dim: int = 4

    def __post_init__(self):
        if self.world_goals and not self.goal_offsets:
            raise ValueError("world_goals=True needs goal_offsets=True (the world goals are the offsets' source)")
        if self.stem_keypoints and not create(self.encoder).branches[0][1].conv_stem:
            raise ValueError(f"stem_keypoints={self.stem_keypoints} needs an encoder with a convolutional stem; "
                             f"{self.encoder} has none")
        if min(self.token_dim, self.keypoints, self.stem_keypoints) < 0 or not (
                self.token_dim or self.keypoints or self.stem_keypoints):
            raise ValueError(f"token_dim ({self.token_dim}), keypoints ({self.keypoints}) and stem_keypoints "
                             f"({self.stem_keypoints}) must be >= 0 and not all 0 (the head would not see the image)")

    @property
    def image_size(self) -> int:
        return create(self.encoder).image_size


def spatial_keypoints(logits: jax.Array) -> jax.Array:
    """Spatial soft-argmax over a square patch grid: logits [B, N, K] -> [B, 2K], each keypoint's expected (x, y)
    in [-1, 1] under softmax(logits) over the N = g x g patches (where in the image each learned feature is)."""
    b, n, k = logits.shape
    g = int(round(n ** 0.5))
    if g * g != n:
        raise ValueError(f"spatial keypoints need a square patch grid; got {n} tokens")
    coords = jnp.linspace(-1.0, 1.0, g)
    xy = jnp.stack(jnp.meshgrid(coords, coords, indexing="xy"), -1).reshape(n, 2)  # token order: row-major
    attn = jax.nn.softmax(logits, axis=1)
    return jnp.einsum("bnk,nc->bkc", attn, xy).reshape(b, 2 * k)


GOAL_OFFSET_DIM = 7  # grasp point - TCP (3), release point - TCP (3), in m / 0.1; grasp yaw - TCP yaw, in rad / 0.1
GOAL_OFFSET_SCALE = 0.1  # m (rad for the yaw): the offsets' unit inside the network
WORLD_GOAL_ORIGIN = (0.42, 0.0, 0.16, 0.43, 0.0, 0.21, 0.0)  # m (rad): about the demos' mean grasp / release point
#   (and yaw 0); with world_goals the head predicts the points relative to this, so its outputs start near 0
CONTROL_PROPRIO = (14, 19)  # p_t's TCP height and gripper width: what relative control reads besides the offsets
PERCEPTION_PROPRIO = (15, 16, 17, 18, 19)  # p_t's TCP quaternion (wxyz) and gripper width
JOINT_VELOCITY = slice(6, 12)  # p_t's qdot (rad/s), see irr_jax.envs.pick_place
TCP_POS = slice(12, 15)  # p_t's TCP position (m)
TCP_QUAT = slice(15, 19)  # p_t's TCP orientation (wxyz)


def tcp_reference(proprio: jax.Array) -> jax.Array:
    """[B, 7]: p_t's TCP position twice and its yaw (the x axis in the table plane), in 0.1 m / 0.1 rad: what a world
    goal is turned into an offset against (`VisualPolicyConfig.world_goals`)."""
    pos = proprio[:, TCP_POS]
    yaw = jax.vmap(kin.quat_yaw)(proprio[:, TCP_QUAT])
    return jnp.concatenate([pos, pos, yaw[:, None]], -1) / GOAL_OFFSET_SCALE


class ChunkHead(nn.Module):
    """(patch features [B, N, D], normalized proprio [B, P], task [B, G]) -> (normalized chunk [B, H, A],
    goal offsets [B, GOAL_OFFSET_DIM] in units of 0.1 m / 0.1 rad, or None without `goal_offsets`)."""

    config: VisualPolicyConfig

    def _view(self, feats, suffix: str) -> list:
        """One view's image features: reduced tokens flattened and spatial-softmax keypoints (layers per view)."""
        c, parts = self.config, []
        normed = nn.LayerNorm(name=f"token_norm{suffix}")(feats)
        if c.token_dim:  # every patch's reduced token, flattened: position-specific weights downstream
            tokens = nn.Dense(c.token_dim, name=f"token_reduce{suffix}")(normed)
            parts.append(tokens.reshape(tokens.shape[0], -1))
        if c.keypoints:
            parts.append(spatial_keypoints(nn.Dense(c.keypoints, name=f"keypoint_logits{suffix}")(normed)))
        return parts

    @nn.compact
    def __call__(self, feats, proprio, task, stem=None, given_offsets=None, wrist_feats=None, tcp_ref=None):
        """tcp_ref [B, 7]: the TCP's position twice and its yaw, in 0.1 m / 0.1 rad (needed with world_goals)."""
        c = self.config
        parts = []
        if c.stem_keypoints:  # stem [B, h, w, C]: keypoints on the finer grid
            flat = nn.LayerNorm(name="stem_norm")(stem.reshape(stem.shape[0], -1, stem.shape[-1]))
            parts.append(spatial_keypoints(nn.Dense(c.stem_keypoints, name="stem_keypoint_logits")(flat)))
        if c.wrist != (wrist_feats is not None):
            raise ValueError(f"VisualPolicyConfig.wrist={c.wrist} but wrist features were "
                             f"{'not ' if wrist_feats is None else ''}given")
        parts += self._view(feats, "")
        if c.wrist:
            parts += self._view(wrist_feats, "_wrist")
        seen = proprio[:, jnp.array(PERCEPTION_PROPRIO)] if c.relative_perception else proprio
        x = jnp.concatenate(parts + [nn.relu(nn.Dense(c.proprio_embed, name="proprio")(seen)), task], -1)
        offsets = None
        if c.goal_offsets:
            h = nn.relu(nn.LayerNorm(name="offset_norm")(nn.Dense(c.hidden[0], name="offset_hidden")(x)))
            offsets = nn.Dense(GOAL_OFFSET_DIM, name="offset_out")(h)
            if c.world_goals:  # the points in the robot's frame; the offsets from the TCP's exact pose
                world = offsets + jnp.asarray(WORLD_GOAL_ORIGIN) / GOAL_OFFSET_SCALE
                offsets = world - tcp_ref
                d_yaw = offsets[:, 6] * GOAL_OFFSET_SCALE
                offsets = offsets.at[:, 6].set(jnp.arctan2(jnp.sin(d_yaw), jnp.cos(d_yaw)) / GOAL_OFFSET_SCALE)
            control = offsets if given_offsets is None else given_offsets  # teacher forcing / diagnostics
            if c.act_on_offsets:  # control from perception's output alone (no gradient back into perception)
                # and, of p_t, the TCP height and the gripper width only: nothing that tells where in the
                # workspace the arm is, so the control law carries over to layouts the demos never had
                own = proprio[:, jnp.array(CONTROL_PROPRIO)] if c.relative_control else proprio
                x = jnp.concatenate([jax.lax.stop_gradient(control),
                                     nn.relu(nn.Dense(c.proprio_embed, name="act_proprio")(own)), task], -1)
            else:  # predict-then-act on top of the image features
                x = jnp.concatenate([x, control], -1)
        for i, h in enumerate(c.hidden):
            x = nn.relu(nn.LayerNorm(name=f"norm_{i}")(nn.Dense(h, name=f"dense_{i}")(x)))
        y = nn.Dense(c.horizon * c.action_dim, name="out")(x)
        return y.reshape(-1, c.horizon, c.action_dim), offsets


@dataclasses.dataclass(frozen=True)
class Normalization:
    """Per-dimension statistics of the training demonstrations (float32 arrays)."""

    state_mean: np.ndarray
    state_std: np.ndarray
    action_mean: np.ndarray
    action_std: np.ndarray

    def to_json(self) -> dict:
        return {k: np.asarray(v, np.float32).tolist() for k, v in dataclasses.asdict(self).items()}

    @staticmethod
    def from_json(d: dict) -> Normalization:
        return Normalization(**{k: np.asarray(d[k], np.float32) for k in
                                ("state_mean", "state_std", "action_mean", "action_std")})


class VisualPolicy:
    """A trained pi_0: config, parameters {"encoder", "head"} and the demonstrations' normalization."""

    def __init__(self, config: VisualPolicyConfig, params: dict, norm: Normalization, meta: dict | None = None):
        self.config, self.params, self.norm, self.meta = config, params, norm, dict(meta or {})
        self.encoder = create(config.encoder)
        self.head = ChunkHead(config)

    # --- the network -----------------------------------------------------------------------------------
    @staticmethod
    def init_params(config: VisualPolicyConfig, rng: jax.Array) -> dict:
        enc = create(config.encoder)
        k_enc, k_head = jax.random.split(rng)
        enc_params = enc.init(k_enc)
        feats = jax.eval_shape(enc.features, enc_params, jnp.zeros((1, enc.image_size, enc.image_size,
                                                                      enc.channels)))
        stem = (jax.eval_shape(enc.stem_features, enc_params, jnp.zeros((1, enc.image_size, enc.image_size,
                                                                           enc.channels)))
                if config.stem_keypoints else None)
        head = ChunkHead(config).init(k_head, jnp.zeros(feats.shape), jnp.zeros((1, config.proprio_dim)),
                                      jnp.zeros((1, config.task_dim)), None if stem is None else jnp.zeros(stem.shape),
                                      None, jnp.zeros(feats.shape) if config.wrist else None,
                                      jnp.zeros((1, GOAL_OFFSET_DIM)))
        return {"encoder": enc_params, "head": head["params"]}

    def apply_with_offsets(self, params: dict, images, proprio, task, given_offsets=None, wrist_images=None
                           ) -> tuple[jax.Array, jax.Array | None]:
        """The network: (normalized chunk [B, H, A], goal offsets [B, 7] in 0.1 m / 0.1 rad or None) from uint8
        images, raw proprio [B, P] and task [B, G] (and wrist_images [B, H, W, 3] with `config.wrist`: one encoder
        pass over both views). given_offsets [B, 7]: control acts on these instead of the predicted ones
        (training's teacher forcing; diagnostics); the predicted offsets are returned either way."""
        if self.config.wrist and wrist_images is None:
            raise ValueError("this policy sees the wrist camera too (VisualPolicyConfig.wrist=True): pass "
                             "wrist_images (obs['wrist_image']: build the env with wrist_image=True)")
        encoded = self._encode(params, images, wrist_images)
        return self._head(params, encoded, proprio, task, given_offsets)

    def _encode(self, params: dict, images, wrist_images=None) -> tuple:
        """The encoder's one pass: (third-person patch features [B, N, D], wrist features or None, stem map or
        None)."""
        if not self.config.wrist:  # a one-view policy: the wrist view is not its input (and is not encoded)
            wrist_images = None
        both = images if wrist_images is None else jnp.concatenate([images, wrist_images], 0)
        pixels = self.encoder.preprocess(both)
        feats = self.encoder.features(params["encoder"], pixels)
        wrist_feats = None
        if wrist_images is not None:
            feats, wrist_feats = feats[: len(images)], feats[len(images):]
        stem = (self.encoder.stem_features(params["encoder"], pixels[: len(images)])
                if self.config.stem_keypoints else None)
        return feats, wrist_feats, stem

    def _head(self, params: dict, encoded: tuple, proprio, task, given_offsets=None):
        feats, wrist_feats, stem = encoded
        p = (proprio - self.norm.state_mean) / self.norm.state_std
        if not self.config.velocity_input:
            p = p.at[:, JOINT_VELOCITY].set(0.0)
        return self.head.apply({"params": params["head"]}, feats, p, task, stem, given_offsets, wrist_feats,
                               tcp_reference(proprio) if self.config.world_goals else None)

    def apply_normalized(self, params: dict, images, proprio, task, wrist_images=None) -> jax.Array:
        """The normalized chunk [B, H, A] alone."""
        return self.apply_with_offsets(params, images, proprio, task, wrist_images=wrist_images)[0]

    def goal_offsets(self, images, proprio, task, wrist_images=None) -> tuple[jax.Array, jax.Array]:
        """Where this policy thinks the grasp and the release happen, relative to the TCP, [B, 2, 3] in m, and the
        grasp's yaw relative to the TCP's, [B] in rad."""
        if not self.config.goal_offsets:
            raise ValueError("this policy was trained without goal offsets (VisualPolicyConfig.goal_offsets=False)")
        off = self.apply_with_offsets(self.params, images, proprio, task, wrist_images=wrist_images)[1]
        off = off * GOAL_OFFSET_SCALE
        return off[:, :6].reshape(-1, 2, 3), off[:, 6]

    def actions(self, params: dict, images, proprio, task, wrist_images=None) -> jax.Array:
        """Chunks [B, H, A] in the env's action units."""
        y = self.apply_normalized(params, images, proprio, task, wrist_images)
        return y * self.norm.action_std + self.norm.action_mean

    def __call__(self, obs: dict, rng: jax.Array) -> jax.Array:
        """The base-policy contract `(obs, rng) -> chunk [H, 7]` for one env (vmapped by the rollout)."""
        del rng  # deterministic, as OFT's L1 regression head
        return self._chunk(self._encode(self.params, *self._views(obs)), obs)

    def chunk_and_embedding(self, obs: dict, rng: jax.Array, pooling: str = "mean") -> tuple[jax.Array, jax.Array]:
        """(chunk [H, 7], z [d]) for one env from one encoder pass: the chunk of `__call__` and eq. 1's z_t of the
        third-person image with phi = this encoder (`embed`'s value), pooled from the features the head reads.
        The seed lets reward features reuse the policy encoder's forward pass when images, preprocessing and
        weights are identical; here they are the same arrays. Every pooling but "cls"."""
        del rng
        encoded = self._encode(self.params, *self._views(obs))
        return self._chunk(encoded, obs), self.encoder.embed_features(encoded[0], pooling)[0]

    def _views(self, obs: dict) -> tuple:
        """One env's images [1, H, W, 3] (and the wrist view's, or None), checked against what the policy needs."""
        if "image" not in obs:
            raise ValueError("the visual policy needs obs['image']: build the env with render=True and "
                             f"render_size={self.config.image_size}")
        wrist = None
        if self.config.wrist:
            if "wrist_image" not in obs:
                raise ValueError("this visual policy also needs obs['wrist_image']: build the env with "
                                 f"render=True, wrist_image=True and render_size={self.config.image_size}")
            wrist = obs["wrist_image"][None]
        return obs["image"][None], wrist

    def _chunk(self, encoded: tuple, obs: dict) -> jax.Array:
        y = self._head(self.params, encoded, obs["proprio"][None], obs["task"][None])[0]
        chunk = (y * self.norm.action_std + self.norm.action_mean)[0]
        return chunk.at[:, 6].set(jnp.clip(chunk[:, 6], -1.0, 1.0))

    @property
    def env_overrides(self) -> dict:
        """What an env needs to serve this policy: the camera image(s) at the encoder's resolution."""
        over = {"render": True, "render_size": self.config.image_size}
        return {**over, "wrist_image": True} if self.config.wrist else over

    # --- phi: the frozen encoder -------------------------------------------------------------------------
    def embed(self, images: jax.Array, pooling: str = "mean") -> jax.Array:
        """Eq. 1 with phi = this policy's encoder: uint8 [B, H, W, 3] -> z [B, d], L2-normalized."""
        return self.encoder.embed(self.params["encoder"], self.encoder.preprocess(images), pooling)

    def embedding_spec(self, pooling: str = "mean") -> EmbeddingSpec:
        return self.encoder.spec(self.params["encoder"], pooling)

    # --- files -------------------------------------------------------------------------------------------
    def save(self, directory, extra_meta: dict | None = None) -> pathlib.Path:
        """policy.safetensors (encoder + head, "/"-joined paths) and policy.json (config, normalization, phi's
        spec, file hash, and `extra_meta`: how it was made)."""
        d = pathlib.Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        save_native(self.params, d / "policy.safetensors")
        digest = hashlib.sha256((d / "policy.safetensors").read_bytes()).hexdigest()
        spec = dataclasses.asdict(self.embedding_spec())
        meta = {"format": FORMAT, "config": dataclasses.asdict(self.config), "normalization": self.norm.to_json(),
                "phi": {"spec": spec, "encoder_params_hash": params_hash(self.params["encoder"])},
                "weights_sha256": digest, **self.meta, **(extra_meta or {})}
        (d / "policy.json").write_text(json.dumps(meta, indent=2))
        return d

    @classmethod
    def load(cls, directory) -> VisualPolicy:
        d = pathlib.Path(directory)
        meta = read_weights_meta(d, "policy.json", "policy.safetensors", FORMAT, "a visual policy directory")
        c = dict(meta["config"])
        c["hidden"] = tuple(c["hidden"])
        c.setdefault("goal_offsets", False)  # checkpoints from before the fields
        c.setdefault("act_on_offsets", False)
        c.setdefault("stem_keypoints", 0)
        c.setdefault("relative_control", False)
        c.setdefault("relative_perception", False)
        c.setdefault("world_goals", False)
        c.setdefault("wrist", False)
        c.setdefault("velocity_input", True)
        config = VisualPolicyConfig(**c)
        like = jax.eval_shape(lambda k: cls.init_params(config, k), jax.random.PRNGKey(0))
        params = load_native_like(d / "policy.safetensors", like)
        policy = cls(config, params, Normalization.from_json(meta["normalization"]),
                     {k: v for k, v in meta.items() if k not in ("config", "normalization", "format")})
        want = meta["phi"]["encoder_params_hash"]
        if params_hash(params["encoder"]) != want:
            raise ValueError(f"{d}: encoder weights hash {params_hash(params['encoder'])} != recorded {want}")
        return policy
