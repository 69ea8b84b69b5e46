"""Collect simulated teleoperated demonstrations in sessions, as on the real robot, and write them as a dataset.

    irr-jax demos --out data/demos                      # 5 sessions x 49 = 245 demos, 96 px
    irr-jax demos --out runs/tiny --sessions 1 --per-session 4 --image-size 32
    irr-jax demos --out data/demos2 --camera both    # + the wrist camera at the same steps

A session is one sitting of the operator: one draw of the lighting, the camera-pose jitter and the appearance
(`CollectConfig.session_randomization`, sampled from the session's key with `irr_jax.envs.randomize`), shared by
all its demonstrations, so splits by session (`irr_jax.rewards.split_episodes`) mean what they mean on a robot.
Each demonstration: a fresh training layout (`sample_layout`), a fresh operator style (`irr_jax.data.teleop`),
the camera image, proprioception, commanded and executed action, S's clip report and the time stamp at every
5 Hz step, to the end of the m window frames after the attempt. Failed attempts are kept and labelled.
Everything is a function of `CollectConfig.seed`: the same seed gives the same demonstrations.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.data.lerobot_format import DatasetWriter, EpisodeRecord, camera_key
from irr_jax.data.perturbation import PerturbationConfig, PerturbationState, perturbation_step
from irr_jax.data.teleop import TeleopConfig, TeleopState, sample_style, teleop_step
from irr_jax.envs import TerminationCause, make
from irr_jax.envs.config import CAMERAS
from irr_jax.envs.layouts import layout_task_id, sample_layout
from irr_jax.envs.randomize import sample_params
from irr_jax.envs.randomize_config import RandomizationConfig
from irr_jax.progress import progress_bar

INSTRUCTIONS = {"cube_to_container": "put the green cube into the container",
                "cube_to_target_container": ("put the green cube into the blue container",
                                             "put the green cube into the orange container"),
                "cube_to_fixture": "put the green cube into the yellow fixture"}


def instruction(task: str, target: int = 0) -> str:
    """The task's instruction text (for two containers: the one the layout's target names)."""
    text = INSTRUCTIONS.get(task)
    if text is None:
        raise ValueError(f"no instruction for task {task!r}; have {sorted(INSTRUCTIONS)}")
    return text if isinstance(text, str) else text[int(target)]


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    task: str = "cube_to_container"
    sessions: int = 5
    per_session: int = 49  # demonstrations per session (collected in parallel)
    image_size: int = 96  # px, square camera images
    camera: str = "third_person"  # the camera recorded (`CAMERAS`; "wrist": the Hand-E's, for a second-view bank)
    both_cameras: bool = False  # the third-person and the wrist camera of the very same steps (one recording, two
    #                             video features): what the two-view pi_0 trains on, with no second run to agree
    seed: int = 0
    episode_time_s: float = 60.0  # s, an attempt's deadline (a demo still running then is kept as a timeout)
    teleop: TeleopConfig = TeleopConfig()
    perturbation: PerturbationConfig = PerturbationConfig()  # DART pushes on the executed command (off: rate 0)
    # a sitting's conditions: light, camera jitter, colours (drawn once per session)
    session_randomization: RandomizationConfig = RandomizationConfig(
        light_dir_std=0.08, light_intensity_range=(0.85, 1.15), camera_pos_std=0.01, camera_rot_std=0.01,
        object_color_std=0.03, table_color_std=0.03)

    @property
    def scene_randomization(self) -> RandomizationConfig:
        """The sessions' draw as the recorded camera sees it: the wrist camera is bolted to the gripper, so the
        third-person camera's pose jitter between sittings does not move it (light and colours still change)."""
        if self.camera == "wrist":
            return dataclasses.replace(self.session_randomization, camera_pos_std=0.0, camera_rot_std=0.0)
        return self.session_randomization

    def validate(self) -> CollectConfig:
        if self.task not in INSTRUCTIONS:  # the env's task names (TASK_IDS names task 2's targets separately)
            raise ValueError(f"task must be one of {sorted(INSTRUCTIONS)}, got {self.task!r}")
        if self.sessions < 1 or self.per_session < 1:
            raise ValueError(f"sessions ({self.sessions}) and per_session ({self.per_session}) must be >= 1")
        if not self.episode_time_s > 0:
            raise ValueError(f"episode_time_s must be > 0 s, got {self.episode_time_s}")
        if self.image_size < 8:
            raise ValueError(f"image_size must be >= 8 px, got {self.image_size}")
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {self.camera!r}")
        if self.both_cameras and self.camera != "third_person":
            raise ValueError(f"both_cameras records the wrist view beside the third-person one: camera must be "
                             f"'third_person', got {self.camera!r}")
        self.teleop.validate()
        self.perturbation.validate()
        return self


def make_env(config: CollectConfig):
    return make(config.task, render=True, render_size=config.image_size, episode_time=config.episode_time_s,
                render_camera=config.camera, wrist_image=config.both_cameras)


def _session_fn(env, config: CollectConfig):
    """Compiled: one session's demonstrations from its key: the reset observations, per-step records [T, N, ...]
    of the command and of the state it led to, the layouts and the operator styles."""
    n, steps = config.per_session, env.config.max_episode_steps

    def run(key):
        _, k_layout, k_style, k_noise, k_run = jax.random.split(key, 5)
        scene = _scene_of(env, config, key)
        layouts = jax.vmap(lambda k: sample_layout(k, env.config))(jax.random.split(k_layout, n))
        styles = jax.vmap(lambda k: sample_style(k, config.teleop))(jax.random.split(k_style, n))
        state = jax.vmap(env.reset_to_layout)(layouts, jax.random.split(k_noise, n))
        cs = state.pipeline_state.replace(scene=jax.tree.map(lambda v: jnp.broadcast_to(v, (n,) + v.shape), scene))
        state = state.replace(pipeline_state=cs)
        state = state.replace(obs={**state.obs, "image": jax.vmap(env.render)(state)["rgb"]})  # the session's scene
        if config.both_cameras:  # reset rendered the wrist view with the default scene too
            state = state.replace(obs={**state.obs, "wrist_image": jax.vmap(env.render_wrist)(state)})
        first = jax.vmap(env.policy_obs)(state)
        ops = jax.vmap(lambda _: TeleopState.initial())(jnp.arange(n))
        pushes = jax.vmap(lambda _: PerturbationState.initial())(jnp.arange(n))
        perturb = config.perturbation

        def step(carry, k):
            state, ops, pushes = carry
            ops2, action = jax.vmap(lambda s, o, st, kk: teleop_step(s, o, st, kk, config.teleop))(
                ops, jax.vmap(env.policy_obs)(state), styles, jax.random.split(k, n))
            command = action  # the label: the operator's command
            if perturb.enabled:  # DART: the arm executes the command plus a push (own keys: the rest is unchanged)
                pushes2, push = jax.vmap(lambda s, kk: perturbation_step(s, kk, perturb))(
                    pushes, jax.random.split(jax.random.fold_in(k, 1), n))
                command = action.at[:, :3].add(push)
            else:
                pushes2, push = pushes, jnp.zeros((n, 3))
            new = jax.vmap(env.step)(state, command)
            live = state.done == 0
            after = jax.vmap(env.policy_obs)(new)
            cs = new.pipeline_state
            rec = {"action": action, "executed_action": cs.a_exec, "clipped": cs.clipped, "live": live,
                   "image": after["image"], "state": after["proprio"], "window_frame": new.info["window_frame"] > 0,
                   "phase": cs.phase, "cause": cs.cause, "pushed": jnp.any(push != 0, -1)}
            if "wrist_image" in after:
                rec["wrist_image"] = after["wrist_image"]
            keep = lambda a, b: jnp.where(jnp.reshape(live, live.shape + (1,) * (a.ndim - 1)), a, b)
            return (jax.tree.map(keep, new, state), jax.tree.map(keep, ops2, ops),
                    jax.tree.map(keep, pushes2, pushes)), rec

        _, recs = jax.lax.scan(step, (state, ops, pushes), jax.random.split(k_run, steps))
        head = {"image": first["image"], "state": first["proprio"], "phase": state.pipeline_state.phase,
                **({"wrist_image": first["wrist_image"]} if "wrist_image" in first else {})}
        return head, recs, layouts, styles

    return jax.jit(run)


def _scene_of(env, config: CollectConfig, session_key: jax.Array):
    """The sitting's appearance (light, camera jitter, colours) from its session key: one draw shared by its demos."""
    k_scene = jax.random.split(session_key, 5)[0]
    return sample_params(k_scene, env.renderer.default_params(), config.scene_randomization, env._slots)


def session_scene(env, session: int, config: CollectConfig = CollectConfig()):
    """The `SceneParams` of demo-collection sitting `session` of `config` (its seed and randomization; the camera
    the env renders decides whether the camera-pose jitter applies, as in `CollectConfig.scene_randomization`):
    the very scene that sitting's demos were recorded in, or, past `config.sessions`, a sitting no demo was."""
    if session < 0:
        raise ValueError(f"session must be >= 0, got {session}")
    cfg = dataclasses.replace(config, camera=env.config.render_camera)
    return _scene_of(env, cfg, jax.random.fold_in(jax.random.PRNGKey(config.seed), session))


def _episode(first: dict, recs: dict, i: int) -> dict:
    """Rows of demo i: the reset observation and each state after a command, with the command issued at it (the
    terminal row, after the last window frame, gets a motionless command that keeps the gripper's)."""
    live = recs["live"][:, i]
    steps = int(live.sum())
    if steps == 0 or not live[:steps].all():
        raise RuntimeError(f"demo {i}: the record is not one contiguous episode")
    obs = lambda key: np.concatenate([first[key][i][None], recs[key][:steps, i]])
    act = recs["action"][:steps, i]
    hold = np.zeros((1, act.shape[1]), act.dtype)
    hold[0, 6] = act[-1, 6]
    return {"frames": obs("image"), "state": obs("state"), "phase": obs("phase").astype(np.int64),
            "window_frame": np.concatenate([[False], recs["window_frame"][:steps, i]]),
            "action": np.concatenate([act, hold]),
            "executed_action": np.concatenate([recs["executed_action"][:steps, i], np.zeros_like(hold)]),
            "clipped": np.concatenate([recs["clipped"][:steps, i], [False]]),
            "cause": TerminationCause(int(recs["cause"][steps - 1, i])),
            "pushed_steps": int(recs["pushed"][:steps, i].sum()),
            **({"more_frames": {camera_key("wrist"): obs("wrist_image")}} if "wrist_image" in recs else {})}


@functools.lru_cache(maxsize=2)
def _compiled(config: CollectConfig):
    """(env, compiled session function) for the parts of a config that shape the computation (not seed, sessions)."""
    env = make_env(config)
    return env, _session_fn(env, config)


def _env(config: CollectConfig):
    """The (cached) env that collects `config`'s demos."""
    return _compiled(dataclasses.replace(config, seed=0, sessions=1))[0]


def episode_records(config: CollectConfig, progress: bool = True):
    """Yield every demonstration of every session as an `EpisodeRecord`, in order (session by session)."""
    config = config.validate()
    env, run = _compiled(dataclasses.replace(config, seed=0, sessions=1))
    root = jax.random.PRNGKey(config.seed)
    bar = progress_bar(config.sessions * config.per_session, "demo", progress)
    for s in range(config.sessions):
        first, recs, layouts, styles = jax.tree.map(np.asarray, run(jax.random.fold_in(root, s)))
        for i in range(config.per_session):
            ep = _episode(first, recs, i)
            cause = ep.pop("cause")
            pushed = ep.pop("pushed_steps")
            layout = layouts[i].astype(np.float32)
            target = int(round(float(layout[9])))
            yield EpisodeRecord(
                **ep, task=instruction(config.task, target),
                env_task_id=int(layout_task_id(jnp.asarray(layout), env.config)), session=s, seed=config.seed,
                layout=layout, cause=cause.name.lower(), success=cause == TerminationCause.SUCCESS,
                extra={"teleop_speed_m_per_step": float(styles.speed[i]),
                       "teleop_misgrasp": bool(styles.misgrasp[i]),
                       **({"perturbed_steps": pushed} if config.perturbation.enabled else {})})
            bar(1)
    bar(None)


def dataset_writer(config: CollectConfig, out, overwrite: bool = False) -> DatasetWriter:
    """The LeRobot-layout writer for demos of `config` (its fps, image size, and the collection's own metadata)."""
    env = _env(config.validate())
    return DatasetWriter(out, fps=round(1.0 / env.config.ctrl_dt), image_size=config.image_size,
                         robot_type="comau_racer3_hande", overwrite=overwrite, camera=camera_key(config.camera),
                         more_cameras=(camera_key("wrist"),) if config.both_cameras else (),
                         extra_info={"irr_jax": {"collect_config": _jsonable(config), "env_task": config.task,
                                                 "window_steps": env.config.window_steps}})


def collect(config: CollectConfig, out, progress: bool = True, overwrite: bool = False) -> dict:
    """Collect every session into the dataset at `out` (LeRobot layout); returns a summary."""
    config = config.validate()
    env = _env(config)
    writer = dataset_writer(config, out, overwrite)
    t0 = time.perf_counter()
    records = []
    for rec in episode_records(config, progress):
        writer.add_episode(rec)
        records.append(_summary_row(rec))
    writer.close()
    summary = summarize(records, env.config.ctrl_dt, time.perf_counter() - t0, config.sessions)
    summary["bytes_on_disk"] = sum(f.stat().st_size for f in pathlib.Path(out).rglob("*") if f.is_file())
    return summary


def collect_in_memory(config: CollectConfig, progress: bool = True):
    """Collect into memory (no files; for machines without pyarrow/PyAV): (`InMemoryDemos`, summary)."""
    from irr_jax.data.memory import InMemoryDemos

    env = _env(config.validate())
    t0 = time.perf_counter()
    records = list(episode_records(config, progress))
    demos = InMemoryDemos(records, fps=round(1.0 / env.config.ctrl_dt),
                          name=f"<in memory: {config.sessions} x {config.per_session} demos, seed {config.seed}>",
                          camera=camera_key(config.camera))
    summary = summarize([_summary_row(r) for r in records], env.config.ctrl_dt, time.perf_counter() - t0,
                        config.sessions)
    summary["bytes_in_memory"] = int(sum(r.frames.nbytes + r.state.nbytes + r.action.nbytes
                                         + sum(f.nbytes for f in (r.more_frames or {}).values()) for r in records))
    return demos, summary


def _summary_row(rec: EpisodeRecord) -> tuple[str, int]:
    return rec.cause, len(rec.frames)


def summarize(rows: list[tuple[str, int]], dt: float, wall_s: float, sessions: int) -> dict:
    """Counts, causes and lengths (s) of collected demos [(cause, frames)]."""
    causes, lengths = [c for c, _ in rows], [n for _, n in rows]
    return {"episodes": len(causes), "sessions": sessions, "successes": causes.count("success"),
            "causes": {c: causes.count(c) for c in sorted(set(causes))},
            "length_s": {"mean": float(np.mean(lengths)) * dt, "min": float(np.min(lengths)) * dt,
                         "max": float(np.max(lengths)) * dt},
            "frames": int(np.sum(lengths)), "wall_s": wall_s}


def _jsonable(obj):
    return json.loads(json.dumps(dataclasses.asdict(obj), default=str))
