"""Pluggable terminal rewards for the residual learner: r_T from the episode's terminal observation window.

    reward = oracle_reward()                                     # privileged success (stands for the human label)
    reward = geometric_reward(sigma=0.05)                        # dense: how close the cube came to resting inside
    reward = irr_reward(embed, bank, k=5, tau=tau)               # the seed's eq. 5 on the window's embeddings
    reward = irr_bank_reward(phi, ReferenceBank.load(path), k=5)  # eq. 5, the episode's task selecting its bank
    reward = vip_terminal_reward(VIPEncoder.load(path))          # external: VIP's goal distance (irr_jax.external)

A `TerminalReward` has two pure functions, both for one env (the learner vmaps them):
- `frame(obs) -> record`: applied to each window frame's observation dict (`proprio` [20], `task` [4],
  `privileged` [17], and `image` [H, W, 3] uint8 when the env renders); the record is any pytree (a scalar,
  an embedding [d]) and is kept for the m window frames;
- `window(records [m, ...], valid bool [m], cause int32 []) -> r_T` (float32 []), called when the episode ends.
The learner writes r_T as the reward of the episode's last transition (r_t = 0 before it) and never looks
inside, so the IRR reward plugs in without changes to the learner.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp

from irr_jax.envs.config import TABLE_HEIGHT
from irr_jax.envs.termination import ABORTED_CAUSES, CUBE_HALF, TerminationCause
from irr_jax.rewards.knn import success_decision, terminal_reward
from irr_jax.rewards.proprio_gate import gate_passes
from irr_jax.rewards.stillness import stillness_limits, window_motion


@dataclasses.dataclass(frozen=True)
class TerminalReward:
    name: str
    frame: Callable[[dict], object]
    window: Callable[[object, jax.Array, jax.Array], jax.Array]
    needs_image: bool = False  # the env must render (obs["image"]) for `frame`
    eta: float | None = None  # eq. 6's threshold, when the reward has one: the learner counts r_T >= eta


def aborted(cause: jax.Array) -> jax.Array:
    """Whether a termination cause is a safety abort (q_T = 0 for every graded reward)."""
    return jnp.isin(cause, jnp.array([int(c) for c in ABORTED_CAUSES]))


def oracle_reward() -> TerminalReward:
    """1 for a verified success (the env's privileged judgement on every window frame), else 0."""
    return TerminalReward("oracle", frame=lambda obs: jnp.zeros((), jnp.float32),
                          window=lambda rec, valid, cause: (cause == TerminationCause.SUCCESS).astype(jnp.float32))


def geometric_reward(sigma: float = 0.05, height_sigma: float = 0.02) -> TerminalReward:
    """Dense geometric reward: min over window frames of exp(-(d_xy / sigma)^2 - (h / height_sigma)^2).

    d_xy (m): cube centre to target container centre in the table plane; h (m): cube centre height above its
    resting height. 1 for a cube resting at the container centre; 0 after an abort or invalid state."""
    def frame(obs):
        priv = obs["privileged"]
        d = jnp.linalg.norm(priv[0:2] - priv[10:12])
        h = jnp.maximum(priv[2] - TABLE_HEIGHT - CUBE_HALF, 0.0)  # above the resting centre height
        return jnp.exp(-(d / sigma) ** 2 - (h / height_sigma) ** 2)

    def window(rec, valid, cause):
        s = jnp.min(jnp.where(valid, rec, 1.0))
        return jnp.where(jnp.all(valid) & ~aborted(cause), s, 0.0).astype(jnp.float32)

    return TerminalReward("geometric", frame, window)


def irr_reward(embed: Callable[[jax.Array], jax.Array], bank: jax.Array, k: int, tau: float,
               mask: jax.Array | None = None) -> TerminalReward:
    """The seed's eq. 5: r_T = q_T * min_j exp(-d_g(z_j) / tau) over the window's embeddings.

    embed: one image [H, W, 3] uint8 -> normalized embedding z [d] (eq. 1; e.g. a jitted encoder closure);
    bank [N, d]: the task's success-endpoint bank; q_T = 0 for missing frames or aborted attempts."""
    if bank.ndim != 2:
        raise ValueError(f"bank must be [N, d], got {bank.shape}")

    def window(rec, valid, cause):
        return terminal_reward(rec, valid, bank, k, tau, mask, aborted=aborted(cause))

    return TerminalReward("irr", frame=lambda obs: embed(obs["image"]), window=window, needs_image=True)


def irr_bank_reward(phi, bank, k: int, pooling: str | None = None, decision: bool = False,
                    image_key: str = "image") -> TerminalReward:
    """Eq. 5 with a task-conditioned `ReferenceBank` (eq. 2): the episode's task id (obs["task"]) selects the bank
    and its tau inside the jitted window reward; a task without references rewards 0.

    phi: the frozen encoder (a `VisualPolicy` or anything with `embed(images, pooling)` and
    `embedding_spec(pooling)`); its spec must match the bank's (checked here, once); pooling None: the bank's
    own (eq. 1's P is part of the spec). bank.tau is required;
    bank.eta (eq. 6), if recorded, is the reward's `eta` when every task with references shares it.
    decision: r_T = y-hat = [eq. 5's score >= eta_g] (eq. 6; the task's own eta, required), the reward of the
    calibrated variant whose eta was chosen on labelled attempts; otherwise r_T is eq. 5's graded score.
    A bank with a proprioceptive gate (`irr_jax.rewards.proprio_gate`) sets q_T = 0 for a window with a frame
    whose gated p_t dimensions (obs["proprio"]) leave the task's range of successful demo windows, and a bank with
    a stillness limit (`irr_jax.rewards.stillness`) for a window whose frames' embeddings move more than it.
    image_key: the observation's image that the bank's camera saw: "image" (the env's own camera) or "wrist_image"
    (the second view, when the env serves it beside the third-person image the policy reads)."""
    if image_key not in ("image", "wrist_image"):
        raise ValueError(f"image_key must be 'image' or 'wrist_image', got {image_key!r}")
    if decision and (bank.eta is None or len(bank.eta) != bank.num_tasks):
        raise ValueError("decision=True needs an eta per task in the bank (irr_jax.rewards.demo_bank or "
                         "irr-jax calibrate --calibrate)")
    pooling = bank.spec.pooling if pooling is None else pooling
    bank.spec.check_matches(phi.embedding_spec(pooling))
    if bank.tau is None:
        raise ValueError("the bank has no tau (build it with irr_jax.rewards.demo_bank or set it with with_tau)")
    emb, mask = jnp.asarray(bank.embeddings), jnp.asarray(bank.mask)
    taus = jnp.asarray(bank.tau, jnp.float32)
    num = bank.num_tasks
    etas_g = jnp.asarray(bank.eta if decision else [0.0] * num, jnp.float32)
    gate = bank.proprio_gate
    if gate is not None:
        gate_low, gate_high = gate.arrays()
        gate_dims = jnp.asarray(gate.dims)
    still = None if bank.stillness is None else stillness_limits(bank.stillness)

    def frame(obs):
        rec = {"z": phi.embed(obs[image_key][None], pooling)[0], "task": jnp.argmax(obs["task"]).astype(jnp.int32)}
        if gate is not None:
            rec["p"] = obs["proprio"][gate_dims]
        return rec

    def window(rec, valid, cause):
        g = rec["task"][0]
        known = g < num
        g = jnp.minimum(g, num - 1)
        r = terminal_reward(rec["z"], valid, emb[g], k, taus[g], mask[g], aborted=aborted(cause))
        if gate is not None:  # q_T = 0 outside the successes' proprioceptive range
            r = jnp.where(gate_passes(rec["p"], valid, gate_low[g], gate_high[g]), r, 0.0)
        if still is not None:  # q_T = 0 for a window that changes while it is watched
            r = jnp.where(window_motion(rec["z"], valid) <= still[g], r, 0.0)
        if decision:  # eq. 6; an aborted or invalid attempt (r = 0) is never accepted
            r = success_decision(r, etas_g[g])
        return jnp.where(known & jnp.any(mask[g]), r, 0.0)

    etas = {e for e, n in zip(bank.eta or (), bank.mask.sum(1), strict=False) if n}
    return TerminalReward("irr_decision" if decision else "irr", frame, window, needs_image=True,
                          eta=etas.pop() if len(etas) == 1 else None)
