"""Eq. 2's reference bank from demonstration endpoints, embedded by phi, with tau and a positive-only eta.

    irr-jax bank --data data/demos --policy runs/pi0/policy --out runs/banks/pi0
    bank, report = build_demo_bank(demos, policy, DemoBankConfig())     # demos: a DemoDataset or InMemoryDemos

Any dataset in the project's demo format works (a user's real demonstrations included): the successful episodes
of the bank sessions give one endpoint each (the last frame of their observation window: after the release, the
arm still), embedded by phi through its own preprocessing (eq. 1; `phi.embed`, `phi.embedding_spec`: a
`VisualPolicy` or anything with those two methods). tau per task from leave-one-out distances among the bank
(`select_tau`), by default leaving each entry's whole session out: endpoints of one session share its lighting
and camera pose and sit far closer to each other than to a new session's, so the plain leave-one-out median
would put a new session's successes far out on eq. 4's tail. eta per task, positive-only (no failure labels,
`threshold_positive_only` at the acceptance rate asked), from the eq. 5 rewards of
- `eta_leave_out="session"` (the default): leave one session out, over the bank's own sessions: each bank
  session's successful windows scored against the bank without that session's endpoints, what a new sitting's
  successes score (its light and camera pose unseen by the bank) — and the held-out sessions stay untouched, so
  their sensitivity (`heldout_successes_accepted`) is a test of eta on a sitting nothing was fitted on;
- `eta_leave_out="holdout"`: the held-out sessions' successful windows themselves (eta is then judged on the
  sessions it was fitted on: the report says so, `eta_judged_on_its_own_sessions`); or
- `eta_leave_out="episode"`: the bank's own successful windows, each scored with its own endpoint left out, what a
  success scores under conditions the bank has seen (a simulator's fixed scene, the same sitting on a robot).
With "session" the gates' ranges (below) come from every bank session, the left-out one's included: only the kNN
leaves it out. A user with demos from one sitting only has no session to leave out: "session" refuses, "episode" is
what is left, and its eta says nothing about a new sitting (docs/concepts.md). The held-out sessions' rewards
(successes and failures) are reported either way.
`proprio_gate` (names of p_t dimensions, e.g. "gripper.width") adds a positive-only proprioceptive gate
(`irr_jax.rewards.proprio_gate`): the range of those dimensions over the bank's successful windows, widened by
`proprio_margin`; eta is then chosen on the gated rewards. `stillness` adds the positive-only stillness gate
(`irr_jax.rewards.stillness`): the most the bank's successful windows move in phi, plus `stillness_margin`; eta is
chosen on those gated rewards too.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.data.window_export import stack_window_states, stack_windows
from irr_jax.rewards.bank import ReferenceBank
from irr_jax.rewards.calibration import select_tau, threshold_positive_only
from irr_jax.rewards.knn import terminal_reward
from irr_jax.rewards.proprio_gate import fit_proprio_gate, gate_passes
from irr_jax.rewards.stillness import fit_stillness, stillness_limits, window_motion

ETA_RULES = ("session", "holdout", "episode")  # DemoBankConfig.eta_leave_out: where the positive-only eta comes from


@dataclasses.dataclass(frozen=True)
class DemoBankConfig:
    k: int = 5  # neighbours in eq. 3
    tau_quantile: float = 0.5  # the bank entry at this leave-one-out quantile scores 0.5 (eq. 4)
    tau_leave_out: str = "session"  # "session": each entry's distance to other sessions' entries (what an
    #                                  endpoint of a new session meets); "episode": to every other entry
    acceptance: float = 0.9  # positive-only eta accepts this fraction of held-out successes (eq. 6)
    eta_leave_out: str = "session"  # eta from: "session": each bank session's successes against the bank without
    #                                  that session; "holdout": the held-out sessions' successes; "episode": the
    #                                  bank's own successes, each without its own endpoint
    holdout_sessions: tuple[int, ...] = (4,)  # sessions that never enter the bank: they test eta (with
    #                                            eta_leave_out="holdout" they choose it)
    pooling: str = "mean"  # eq. 1's P
    batch: int = 64  # images per embedding call (one compiled shape)
    proprio_gate: tuple[str, ...] = ()  # p_t dimensions gated to the successes' range (empty: no gate)
    proprio_margin: float = 0.002  # widening of the gate's range on both sides (the dimensions' units: m, rad)
    stillness: bool = False  # gate windows that move in phi more than the successful bank windows do
    stillness_margin: float = 0.005  # added to that largest motion (phi's L2-normalized embedding distance)

    def validate(self) -> DemoBankConfig:
        if self.k < 1 or self.batch < 1:
            raise ValueError(f"k ({self.k}) and batch ({self.batch}) must be >= 1")
        if not 0 < self.acceptance <= 1:
            raise ValueError(f"acceptance must be in (0, 1], got {self.acceptance}")
        if self.tau_leave_out not in ("session", "episode"):
            raise ValueError(f"tau_leave_out must be 'session' or 'episode', got {self.tau_leave_out!r}")
        if self.eta_leave_out not in ETA_RULES:
            raise ValueError(f"eta_leave_out must be one of {ETA_RULES}, got {self.eta_leave_out!r}")
        if self.proprio_gate:
            from irr_jax.rewards.proprio_gate import proprio_dims

            proprio_dims(self.proprio_gate)  # names checked here, before any embedding
        if not self.proprio_margin >= 0:
            raise ValueError(f"proprio_margin must be >= 0, got {self.proprio_margin}")
        if not self.stillness_margin >= 0:
            raise ValueError(f"stillness_margin must be >= 0, got {self.stillness_margin}")
        return self


_EMBED_FNS: dict = {}  # (id(phi), pooling) -> (phi, jitted embed): one compile per encoder, pooling and batch


def embed_images(phi, images: np.ndarray, pooling: str, batch: int) -> np.ndarray:
    """uint8 [n, H, W, 3] -> z [n, d] in fixed-size batches (the last one padded), one compiled call."""
    key = (id(phi), pooling)
    if key not in _EMBED_FNS or _EMBED_FNS[key][0] is not phi:  # the entry keeps phi alive: ids are not reused
        _EMBED_FNS[key] = (phi, jax.jit(lambda x: phi.embed(x, pooling)))
    fn = _EMBED_FNS[key][1]
    n = len(images)
    out = []
    for i in range(0, n, batch):
        part = images[i:i + batch]
        pad = batch - len(part)
        if pad:
            part = np.concatenate([part, np.repeat(part[-1:], pad, 0)])
        out.append(np.asarray(fn(jnp.asarray(part)))[: batch - pad])
    return np.concatenate(out) if out else np.zeros((0, phi.embedding_spec(pooling).dim), np.float32)


def _windows(demos, rows: list[dict], size: int) -> np.ndarray:
    """[n, m, H, W, 3]: the rows' observation-window frames (all of one length m), at phi's image size."""
    wins = stack_windows(demos, [r["episode_index"] for r in rows])
    if len(wins) and wins.shape[2] != size:
        raise ValueError(f"demo frames are {wins.shape[2]} px; phi takes {size} px (collect at that size)")
    return wins


def _embed_windows(phi, wins: np.ndarray, cfg) -> np.ndarray:
    """Eq. 1 on every frame of the windows wins [n, m, H, W, 3]: z [n, m, d]."""
    n, m = wins.shape[:2]
    return embed_images(phi, wins.reshape(n * m, *wins.shape[2:]), cfg.pooling, cfg.batch).reshape(n, m, -1)


def _window_rewards(bank, zw, rows, row_tasks, cfg, leave_out: str | None = None,
                    states: np.ndarray | None = None) -> np.ndarray:
    """Eq. 5 reward of each row's observation window (its frames' embeddings zw [n, m, d], `_embed_windows`)
    against its task's bank [n]; leave_out "episode": the episode's own bank endpoint (matched by episode id) is
    masked out of its kNN, "session": every endpoint of its session; states [n, m, 20]: the windows' p_t, for the
    bank's proprioceptive gate (required when it has one)."""
    n, m = zw.shape[:2]
    rewards = np.zeros(n, np.float32)
    valid = jnp.ones((1, m), bool)
    for g in np.unique(row_tasks):
        emb, mask = bank.task_bank(int(g))
        sel = np.flatnonzero(row_tasks == g)
        masks = np.repeat(np.asarray(mask)[None], len(sel), 0)
        if leave_out == "episode":
            slot = {e: i for i, e in enumerate(bank.episode_ids[int(g)])}
            for j, i in enumerate(sel):
                masks[j, slot[str(rows[i]["episode_index"])]] = False
        elif leave_out == "session":
            sessions = np.asarray(bank.session_ids[int(g)])
            for j, i in enumerate(sel):
                masks[j, : len(sessions)] &= sessions != str(rows[i].get("session", 0))
            if (short := masks.sum(1).min()) < cfg.k:
                raise ValueError(f"task {int(g)}: leaving a session out leaves {short} bank endpoints, fewer than "
                                 f"k={cfg.k}")
        fn = jax.vmap(lambda z, msk, e=emb, t=bank.tau[int(g)]: terminal_reward(z[None], valid, e, cfg.k, t, msk)[0])
        rewards[sel] = np.asarray(fn(jnp.asarray(zw[sel]), jnp.asarray(masks)))
    if bank.proprio_gate is not None:
        if states is None:
            raise ValueError("the bank has a proprioceptive gate: the windows' states are needed")
        low, high = bank.proprio_gate.arrays()
        dims = np.asarray(bank.proprio_gate.dims)
        ok = jax.vmap(lambda p, g: gate_passes(p, jnp.ones(m, bool), low[g], high[g]))(
            jnp.asarray(states[:, :, dims]), jnp.asarray(row_tasks))
        rewards = np.where(np.asarray(ok), rewards, 0.0)
    if bank.stillness is not None:
        moved = np.asarray(window_motion(jnp.asarray(zw), jnp.ones((n, m), bool)))
        rewards = np.where(moved <= np.asarray(stillness_limits(bank.stillness))[row_tasks], rewards, 0.0)
    return rewards.astype(np.float32)


ETA_FROM = {"session": "bank successes, each against the bank without its own session",
            "holdout": "held-out sessions' successes", "episode": "bank successes, each without its own endpoint"}


def build_demo_bank(demos, phi, config: DemoBankConfig = DemoBankConfig()) -> tuple[ReferenceBank, dict]:
    """(bank with tau and eta per task, report) from the demos' successful endpoints; see the module docstring."""
    cfg = config.validate()
    spec = phi.embedding_spec(cfg.pooling)
    rows = demos.episodes
    ok = [r for r in rows if r.get("success", False)]
    bank_rows = [r for r in ok if r.get("session", 0) not in cfg.holdout_sessions]
    held = [r for r in rows if r.get("session", 0) in cfg.holdout_sessions]
    if not bank_rows:
        raise ValueError(f"{demos.root}: no successful episodes outside the held-out sessions {cfg.holdout_sessions}")
    if not any(r.get("success", False) for r in held):
        raise ValueError(f"{demos.root}: no successful episode in the held-out sessions {cfg.holdout_sessions} "
                         "(positive-only eta needs some)")
    tasks = np.array([int(r.get("env_task_id", 0) or 0) for r in bank_rows])
    num_tasks = int(tasks.max()) + 1
    bank_sessions = np.array([int(r.get("session", 0)) for r in bank_rows])
    if cfg.eta_leave_out == "session":
        for g in range(num_tasks):
            if len(sessions := np.unique(bank_sessions[tasks == g])) < 2:
                raise ValueError(f"{demos.root}: task {g}'s bank endpoints come from {len(sessions)} session "
                                 f"{sessions.tolist()}: leaving one session out for eta needs two or more (with one "
                                 "sitting of demos, eta_leave_out='episode' is what is left, and it says nothing about "
                                 "a new sitting)")
    bank_wins = _windows(demos, bank_rows, spec.image_size)  # read once: the endpoints and, for eta, the windows
    z = embed_images(phi, bank_wins[:, -1], cfg.pooling, cfg.batch)
    bank = ReferenceBank.from_endpoints(z, tasks, [str(r["episode_index"]) for r in bank_rows],
                                        [str(r.get("session", 0)) for r in bank_rows], spec, num_tasks)
    taus = []
    for g in range(num_tasks):
        if bank.size(g) <= cfg.k:
            raise ValueError(f"task {g} has {bank.size(g)} bank endpoints; tau needs more than k={cfg.k}")
        emb, mask = bank.task_bank(g)
        groups = None
        if cfg.tau_leave_out == "session":  # one row per bank slot (padding rows are masked out)
            groups = np.full(len(mask), "<pad>", object)
            groups[: bank.size(g)] = bank.session_ids[g]
        taus.append(select_tau(emb, cfg.k, mask, cfg.tau_quantile, groups))
    bank = bank.with_tau(taus)
    held_tasks = np.array([int(r.get("env_task_id", 0) or 0) for r in held])
    held_wins = _windows(demos, held, spec.image_size)
    bank_states = held_states = None
    if cfg.proprio_gate:  # positive-only: the successful bank windows' ranges
        bank_states = stack_window_states(demos, [r["episode_index"] for r in bank_rows])
        held_states = stack_window_states(demos, [r["episode_index"] for r in held])
        bank = bank.with_proprio_gate(fit_proprio_gate(bank_states, tasks, num_tasks, cfg.proprio_gate,
                                                       cfg.proprio_margin))
    # the bank windows' frames, embedded once for what needs them: the stillness limit and the own-success rewards
    zb = _embed_windows(phi, bank_wins, cfg) if cfg.stillness or cfg.eta_leave_out != "holdout" else None
    if cfg.stillness:  # positive-only: how much the successful bank windows move in phi
        bank_motion = np.asarray(window_motion(jnp.asarray(zb), jnp.ones(zb.shape[:2], bool)))
        bank = bank.with_stillness(fit_stillness(bank_motion, tasks, num_tasks, cfg.stillness_margin))
    rewards = _window_rewards(bank, _embed_windows(phi, held_wins, cfg), held, held_tasks, cfg, states=held_states)
    success = np.array([bool(r.get("success", False)) for r in held])
    own = None
    if cfg.eta_leave_out != "holdout":  # the bank's successes, each without its own endpoint or its own session's
        own = _window_rewards(bank, zb, bank_rows, tasks, cfg, leave_out=cfg.eta_leave_out, states=bank_states)
    etas, per_task = [], {}
    for g in range(num_tasks):
        sel = success & (held_tasks == g)
        if not sel.any():
            raise ValueError(f"task {g}: no held-out successful episode to choose eta from")
        chosen = rewards[sel] if own is None else own[tasks == g]
        th = threshold_positive_only(chosen, cfg.acceptance)
        etas.append(th.eta)
        fails = rewards[~success & (held_tasks == g)]
        per_task[str(g)] = {"bank_endpoints": bank.size(g), "tau": bank.tau[g], "eta": th.eta, "rule": th.rule,
                            "eta_from": ETA_FROM[cfg.eta_leave_out],
                            "eta_judged_on_its_own_sessions": own is None,
                            "labels_used": th.labels_used, "heldout_successes": int(sel.sum()),
                            "heldout_success_reward_median": float(np.median(rewards[sel])),
                            "heldout_successes_accepted": int((rewards[sel] >= th.eta).sum()),
                            "heldout_failures": int(len(fails)),
                            "heldout_failures_accepted": int((fails >= th.eta).sum())}
        if own is not None:
            per_task[str(g)]["bank_success_reward_median"] = float(np.median(own[tasks == g]))
            if cfg.eta_leave_out == "session":  # what each left-out sitting's successes scored, and kept
                own_g, sess_g = own[tasks == g], bank_sessions[tasks == g]
                per_task[str(g)]["left_out_sessions"] = {
                    str(v): {"successes": int((sess_g == v).sum()),
                             "accepted": int((own_g[sess_g == v] >= th.eta).sum()),
                             "reward_median": float(np.median(own_g[sess_g == v]))} for v in np.unique(sess_g)}
    bank = bank.with_eta(etas)
    report = {"data": str(demos.root), "camera": getattr(demos, "camera", None), "spec": dataclasses.asdict(spec),
              "config": dataclasses.asdict(cfg), "window_frames": held_wins.shape[1], "tasks": per_task}
    if bank.proprio_gate is not None:
        report["proprio_gate"] = bank.proprio_gate.to_json()
    if bank.stillness is not None:
        report["stillness"] = {"limit": list(bank.stillness), "margin": cfg.stillness_margin,
                               "bank_window_motion_quantiles": {f"q{q}": float(np.quantile(bank_motion, q / 100))
                                                                for q in (50, 90, 99, 100)}}
    return bank, report


def bank_camera(rep: dict | None, bank: str) -> str:
    """The camera whose frames the bank's endpoints are (its report's "camera", e.g. observation.images.wrist), as
    an `EnvConfig.render_camera`: the reward's window frames must come from the same view. Banks whose report does
    not say were built from third-person demos (every bank before the wrist camera existed)."""
    from irr_jax.data.lerobot_format import camera_name
    from irr_jax.envs.config import CAMERAS

    key = (rep or {}).get("camera")
    camera = camera_name(str(key)) if key else "third_person"
    if camera not in CAMERAS:
        raise ValueError(f"bank {bank}: its report names camera {key!r}, not one of the cell's {CAMERAS}")
    return camera


def save_demo_bank(bank: ReferenceBank, report: dict, out) -> None:
    """OUT.safetensors and OUT.json (the bank) and OUT.report.json (how it was built), parents created."""
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    bank.save(out)
    pathlib.Path(str(out) + ".report.json").write_text(json.dumps(report, indent=2))
