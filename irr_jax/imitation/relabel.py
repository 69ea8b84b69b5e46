"""DAgger: roll a learned base policy out, and have the operator's law label every state it visits.

    irr-jax relabel --policy runs/pi0/policy --out runs/pi0_dagger1.npz --episodes 98 --seed 1
    irr-jax train-base --data data/demos ... --relabelled runs/pi0_dagger1.npz   # train on both

Imitation from demonstrations compounds its errors: a policy a few centimetres off the operator's path sees states
no demonstration visited, and nothing taught it how to come back (Ross, Gordon and Bagnell 2011). DART pushes at
collection time (`irr_jax.data.perturbation`) widen the demonstrated states; DAgger goes where the *policy* goes. At
each query a rollout executes the policy's chunk, or with probability `expert_fraction` (DAgger's beta) the
expert's, so that episodes still reach the grasp and the carry; at every state it visits, the label is what the
operator's law would command there (`irr_jax.policies.scripted`, at a teleoperation speed): a chunk of actions
rolled forward from the state, and the goal offsets that the demos' hindsight labels give
(`irr_jax.imitation.training_rows.goal_offset_targets`): where the grasp and the release are, relative to the TCP.

The labeller reads the simulator's privileged poses: it stands in for the operator who, on a real robot, watches
the policy and says what they would have done (or takes over: HG-DAgger). The policy trained on these rows still
reads only the images, p_t and the task. Layouts are training layouts (`sample_layout`), never the validation or
evaluation ones; each episode draws its own lighting, colours and camera jitter from the collection's session
spread. Everything is a function of the seed. The rows go to one `.npz` (uint8 frames; `load_relabelled`).
"""

from __future__ import annotations

import dataclasses
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.envs import TerminationCause, make
from irr_jax.envs.config import TABLE_HEIGHT
from irr_jax.envs.layouts import sample_layout
from irr_jax.envs.randomize import sample_params
from irr_jax.envs.wrappers import where_done
from irr_jax.imitation.training_rows import FIELDS as ROW_FIELDS
from irr_jax.imitation.training_rows import tcp_yaw
from irr_jax.policies.scripted import ScriptConfig, _chunk, _grasp_yaw, _unpack, holding_cube
from irr_jax.policies.visual import GOAL_OFFSET_SCALE, TCP_POS, TCP_QUAT

FORMAT = "irr_jax.relabelled/1"  # the .npz's "format" entry


@dataclasses.dataclass(frozen=True)
class RelabelConfig:
    episodes: int = 98  # rollouts (training layouts), `batch` at a time
    batch: int = 49  # envs per compiled rollout
    expert_fraction: float = 0.3  # beta: chance a query executes the expert's chunk instead of the policy's
    label_speed_m_per_step: float = 0.007  # the labelling operator's TCP speed (the demos': 4-10 mm per step)
    label_rot_speed_rad_per_step: float = 0.06  # (the demos': 0.04-0.08 rad per step)
    release_tolerance_m: float = 0.02  # the labeller opens within this of the container's centre: the demos release
    #                                    anywhere within ~2.3 cm of it (a placement offset up to 1.5 cm, then 8 mm)
    episode_time_s: float = 60.0  # s, each attempt's deadline
    execute: int = 2  # actions executed per query (the rollout contract)
    seed: int = 0

    def validate(self) -> RelabelConfig:
        if self.episodes < 1 or self.batch < 1:
            raise ValueError(f"episodes ({self.episodes}) and batch ({self.batch}) must be >= 1")
        if not 0.0 <= self.expert_fraction <= 1.0:
            raise ValueError(f"expert_fraction must be a probability in [0, 1], got {self.expert_fraction}")
        if not (self.label_speed_m_per_step > 0 and self.label_rot_speed_rad_per_step > 0):
            raise ValueError(f"label speeds must be > 0, got {self.label_speed_m_per_step} m and "
                             f"{self.label_rot_speed_rad_per_step} rad per step")
        if not 0 < self.release_tolerance_m <= 0.04:  # the cube's centre must land within 4.5 cm of the centre
            raise ValueError(f"release_tolerance_m must be in (0, 0.04] m, got {self.release_tolerance_m}")
        if not self.episode_time_s > 0 or self.execute < 1:
            raise ValueError(f"episode_time_s ({self.episode_time_s} s) must be > 0 and execute ({self.execute}) >= 1")
        return self

    @property
    def script(self) -> ScriptConfig:
        return ScriptConfig(max_step=self.label_speed_m_per_step, max_rot_step=self.label_rot_speed_rad_per_step,
                            release_tolerance=self.release_tolerance_m)


def expert_chunk(obs: dict, config: RelabelConfig) -> jax.Array:
    """The labelling operator's chunk [H, 7] at one state: the scripted law aimed at the true cube, at the
    teleoperation speed (no pauses, no aiming error: the correction a careful operator would give)."""
    tcp, mat, width, cube, cube_quat, box = _unpack(obs)
    return _chunk(tcp, mat, width, cube, _grasp_yaw(cube_quat), box, config.script)


def tcp_yaw_of_grasp(cube_quat: np.ndarray) -> np.ndarray:
    """The TCP yaw (rad, of its x axis, as `training_rows.tcp_yaw` reads p_t) at the expert's grasp of a cube [..., 4]:
    tool down (x along world -x at yaw 0), turned by the cube's folded yaw."""
    flat = jnp.asarray(cube_quat, jnp.float32).reshape(-1, 4)
    g = np.asarray(jax.vmap(_grasp_yaw)(flat)).reshape(np.shape(cube_quat)[:-1])
    return np.angle(np.exp(1j * (g + np.pi)))


def offset_labels(tcp: np.ndarray, yaw: np.ndarray, width: np.ndarray, cube: np.ndarray, cube_quat: np.ndarray,
                  box: np.ndarray, script: ScriptConfig | None = None) -> np.ndarray:
    """Goal-offset labels [T, 7] of one rollout's rows, in `training_rows.goal_offset_targets`' units (0.1 m, 0.1 rad).

    Before a grasp: the grasp point is where the expert would close (over the cube, at its grasp height), and its
    yaw the expert's grasp yaw. While the gripper holds the cube: the TCP pose where this holding began (as a demo's
    hindsight label points back to its grasp onset). The release point: over the target container at the release
    height. tcp [T, 3], yaw [T] (rad), width [T] (m), cube [T, 3], cube_quat [T, 4], box [T, 3] (x, y, yaw)."""
    script = script or ScriptConfig()
    t = len(tcp)
    grasp = np.concatenate([cube[:, :2], np.full((t, 1), TABLE_HEIGHT + script.grasp_height)], 1)
    grasp_yaw = tcp_yaw_of_grasp(cube_quat)
    # in the hand: the fingers stopped at the cube's width *around the cube* (the labeller sees where it is; the
    # width alone also passes through that band while closing on nothing)
    near = (np.linalg.norm(cube[:, :2] - tcp[:, :2], axis=-1) < 0.015) & (np.abs(cube[:, 2] - tcp[:, 2]) < 0.04)
    holding = np.asarray(holding_cube(jnp.asarray(width))) & near
    onset = np.zeros(t, int)  # the row where the current holding stretch began
    for i in range(t):  # a rollout's few hundred rows, once per dataset (not a hot path)
        onset[i] = onset[i - 1] if i and holding[i] and holding[i - 1] else i
    grasp = np.where(holding[:, None], tcp[onset], grasp)
    grasp_yaw = np.where(holding, yaw[onset], grasp_yaw)
    release = np.concatenate([box[:, :2], np.full((t, 1), TABLE_HEIGHT + script.release_height)], 1)
    dyaw = np.angle(np.exp(1j * (grasp_yaw - yaw)))[:, None]
    return (np.concatenate([grasp - tcp, release - tcp, dyaw], 1) / GOAL_OFFSET_SCALE).astype(np.float32)


_COMPILED: dict = {}  # (env config, policy, relabel config) -> its jitted rollout: a repeated call does not recompile


def _rollout_fn(env, policy, config: RelabelConfig):
    """Compiled: `batch` episodes from a key: per-step records [T, N, ...] of the state each query saw and its
    expert label, and the final termination causes. The jitted function is kept for the last two (env, policy,
    config) triples: the same policy relabelled again (another seed, a determinism check) reuses the compile. The
    entry holds the policy itself, so its id cannot be reused by another policy while the entry lives."""
    key = (env.config, id(policy), dataclasses.replace(config, seed=0, episodes=config.batch))  # neither is traced
    if key not in _COMPILED:
        while len(_COMPILED) >= 2:
            _COMPILED.pop(next(iter(_COMPILED)))
        _COMPILED[key] = (policy, _build_rollout_fn(env, policy, config))
    return _COMPILED[key][1]


def _build_rollout_fn(env, policy, config: RelabelConfig):
    from irr_jax.data.collect import CollectConfig

    n, ex = config.batch, config.execute
    n_queries = -(-env.config.max_episode_steps // ex)
    spread = CollectConfig().session_randomization

    def run(key):
        k_layout, k_scene, k_reset, k_run = jax.random.split(key, 4)
        layouts = jax.vmap(lambda k: sample_layout(k, env.config))(jax.random.split(k_layout, n))
        state = jax.vmap(env.reset_to_layout)(layouts, jax.random.split(k_reset, n))
        scenes = jax.vmap(lambda k: sample_params(k, env.renderer.default_params(), spread, env._slots))(
            jax.random.split(k_scene, n))
        cs = state.pipeline_state.replace(scene=scenes)
        state = state.replace(pipeline_state=cs, obs=jax.vmap(env._obs)(cs))

        def query(state, k):
            k_pol, k_mix = jax.random.split(k)
            obs = jax.vmap(env.policy_obs)(state)
            learned = jax.vmap(policy)(obs, jax.random.split(k_pol, n))
            expert = jax.vmap(lambda o: expert_chunk(o, config))(obs)
            use_expert = jax.random.bernoulli(k_mix, config.expert_fraction, (n,))
            chunk = jnp.where(use_expert[:, None, None], expert, learned)

            def act(s, a):
                o = jax.vmap(env.policy_obs)(s)
                rec = {**{k: o[k] for k in ("image", "wrist_image") if k in o}, "proprio": o["proprio"],
                       "task": o["task"], "privileged": o["privileged"],
                       "target": jax.vmap(lambda ob: expert_chunk(ob, config))(o),
                       "acting": (s.done == 0) & (s.pipeline_state.phase == 0), "expert": use_expert}
                new = jax.vmap(env.step)(s, a)
                return where_done(s.done, s, new), rec

            return jax.lax.scan(act, state, jnp.swapaxes(chunk[:, :ex], 0, 1))

        state, recs = jax.lax.scan(query, state, jax.random.split(k_run, n_queries))
        recs = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), recs)
        return recs, state.pipeline_state.cause

    return jax.jit(run)


def relabelled_rollouts(policy, config: RelabelConfig = RelabelConfig(), task: str = "cube_to_container",
                        progress: bool = True) -> tuple[dict, dict]:
    """(rows, summary): every acting state of `config.episodes` rollouts of `policy` (a `VisualPolicy`), with the
    expert's labels. rows: frames [R, H, W, 3] uint8 (and wrist_frames with a two-view policy), state [R, 20],
    task [R, K], target [R, H, 7] (the expert's chunk), offsets [R, 7], episode [R], expert [R] (the row's query
    executed the expert's chunk), privileged [R, 17] (what the labeller saw)."""
    from irr_jax.progress import progress_bar

    config = config.validate()
    if task != "cube_to_container":
        raise ValueError(f"relabelling is implemented for cube_to_container only, got task {task!r}")
    env = make(task, episode_time=config.episode_time_s, **policy.env_overrides)
    run = _rollout_fn(env, policy, config)
    wrist = bool(getattr(policy.config, "wrist", False))
    parts, causes, t0 = [], [], time.perf_counter()
    batches = -(-config.episodes // config.batch)
    bar = progress_bar(batches, "batch", progress)
    for b in range(batches):
        recs, cause = jax.tree.map(np.asarray, run(jax.random.fold_in(jax.random.PRNGKey(config.seed), b)))
        for i in range(min(config.batch, config.episodes - b * config.batch)):
            keep = recs["acting"][:, i]
            if not keep.any():
                continue
            p, v = recs["proprio"][keep, i], recs["privileged"][keep, i]
            row = {"frames": recs["image"][keep, i], "state": p, "task": recs["task"][keep, i],
                   "target": recs["target"][keep, i],
                   "offsets": offset_labels(p[:, TCP_POS], tcp_yaw(p[:, TCP_QUAT]), p[:, 19], v[:, 0:3],
                                            v[:, 3:7], v[:, 10:13], config.script),
                   "episode": np.full(int(keep.sum()), len(causes)), "expert": recs["expert"][keep, i],
                   "privileged": v}  # the labeller's view (not trained on): the labels can be recomputed
            if wrist:
                row["wrist_frames"] = recs["wrist_image"][keep, i]
            parts.append(row)
            causes.append(TerminationCause(int(cause[i])).name.lower())
        bar(1)
    bar(None)
    rows = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    summary = {"episodes": len(causes), "rows": int(len(rows["frames"])),
               "causes": {c: causes.count(c) for c in sorted(set(causes))},
               "expert_query_fraction": float(rows["expert"].mean()), "wall_s": time.perf_counter() - t0,
               "config": dataclasses.asdict(config)}
    return rows, summary


def save_relabelled(path, rows: dict, summary: dict) -> pathlib.Path:
    """Write the rows (and the summary as JSON text) to one .npz."""
    import json

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez(f, format=np.array(FORMAT), summary=np.array(json.dumps(summary)), **rows)
    return path


def load_relabelled(path, wrist: bool = False, task_dim: int | None = None) -> dict:
    """Rows of a `save_relabelled` file, checked: the training fields (`ROW_FIELDS`, and `wrist_frames` when the
    policy reads the wrist view), all with one row count."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no relabelled rollouts there (irr-jax relabel writes them)")
    with np.load(path) as z:
        if "format" not in z.files or str(z["format"]) != FORMAT:
            raise ValueError(f"{path}: not a relabelled-rollouts file (format {FORMAT!r} expected)")
        need = ROW_FIELDS + (("wrist_frames",) if wrist else ())
        missing = [k for k in need if k not in z.files]
        if missing:
            raise ValueError(f"{path}: lacks {missing} (a policy {'with' if wrist else 'without'} the wrist view "
                             "needs these; relabel with a policy of the same views)")
        rows = {k: z[k] for k in need + ("episode",)}
    counts = {k: len(v) for k, v in rows.items()}
    if len(set(counts.values())) != 1:
        raise ValueError(f"{path}: fields have different row counts {counts}")
    if task_dim is not None and rows["task"].shape[1] != task_dim:
        raise ValueError(f"{path}: task one-hot of {rows['task'].shape[1]}, the policy's is {task_dim}")
    return rows
