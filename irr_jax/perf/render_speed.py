"""Renderer throughput: frames/s at 64^2 / 96^2 / 128^2 / 224^2, the ratio to the counted floor and to MuJoCo's own
renderer in the same run, as JSON.

    irr-jax bench render                        # CPU: 16 envs, MuJoCo on OSMesa (MUJOCO_GL=osmesa)
    irr-jax bench render --quick                # tiny, same keys
    MUJOCO_GL=egl irr-jax bench render --envs 1024,4096      # GPU, MuJoCo's renderer on EGL

Workload: `jax.jit(jax.vmap(make_renderer(model, "third_person", S, S, shadows=True)))` on the cell's states after
a reset (median of --reps calls after compilation), the same states through `mujoco.Renderer` (one context).

Floor, counted per frame for this algorithm (every ray against every drawn geom, no culling): FLOPs = pixels x
(primary pass: 15 to rotate the ray into each geom's frame + that geom type's test; normal and colour pass: 36 per
geom; shadow pass per shadow-casting light: 15 + the test), with tests of 12 (plane), 30 (box), 20 (sphere),
26 (ellipsoid), 55 (capsule), 45 (cylinder) FLOPs counting a division or square root as one; bytes = the outputs
written (rgb 3 + depth 4 + segmentation 4 per pixel). Each over this machine's ceilings measured in the same run
(a fused, compute-bound FMA chain; a large copy); the larger time is the floor and names the bound. XLA's own
cost analysis of the compiled batch is reported beside it.
"""

from __future__ import annotations

import os
import time

# MuJoCo picks its GL backend at import: set it before irr_jax imports mujoco (the GPU session passes egl)
os.environ.setdefault("MUJOCO_GL", "osmesa")

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.envs import raycast as rc
from irr_jax.envs.render import make_renderer
from irr_jax.perf.timing import median_seconds

TEST_FLOPS = {rc.PLANE: 12, rc.BOX: 30, rc.SPHERE: 20, rc.ELLIPSOID: 26, rc.CAPSULE: 55, rc.CYLINDER: 45}


def ceilings(reps: int) -> dict:
    """Compute-bound elementwise rate (64 dependent FMAs per element, fused, over 1 M elements; 64 M on a GPU) and
    copy bandwidth (128 MB; 1 GB on a GPU)."""
    gpu = jax.default_backend() != "cpu"  # a GPU needs large arrays, or both kernels measure launch latency
    x = jax.random.normal(jax.random.PRNGKey(0), (1 << (26 if gpu else 20),), jnp.float32)

    def chain(v):
        for _ in range(64):
            v = v * 0.999 + 0.001
        return v

    t = median_seconds(jax.jit(chain), x, reps=reps)
    big = jax.random.normal(jax.random.PRNGKey(1), (1 << (28 if gpu else 25),), jnp.float32)
    tc = median_seconds(jax.jit(lambda a: a + 1.0), big, reps=reps)
    return {"fp32_elementwise_flops_per_s": 2 * 64 * x.size / t, "copy_bytes_per_s": 2 * big.nbytes / tc}


def floor_counts(renderer) -> dict:
    px = renderer.height * renderer.width
    tests = sum(TEST_FLOPS[int(t)] for t in renderer.types)
    g = len(renderer.types)
    shadow_lights = int(np.sum(renderer.light_shadow)) if renderer.shadows else 0
    per_px = (15 * g + tests) + 36 * g + shadow_lights * (15 * g + tests)
    return {"flops_per_frame": float(px * per_px), "bytes_per_frame": float(px * 11)}


def bench_jax(env, n: int, size: int, reps: int) -> dict:
    r = make_renderer(env.mj_model, "third_person", size, size, shadows=True)
    data = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n)).pipeline_state.data
    f = jax.jit(jax.vmap(r))
    t0 = time.perf_counter()
    jax.block_until_ready(f(data))
    compile_s = time.perf_counter() - t0
    t = median_seconds(f, data, reps=reps)
    cost = f.lower(data).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    stats = jax.devices()[0].memory_stats() or {}
    return {"envs": n, "size": size, "seconds": t, "frames_per_s": n / t, "compile_s": compile_s,
            "xla_flops_per_frame": float(cost.get("flops", 0.0)) / n,
            "xla_bytes_per_frame": float(cost.get("bytes accessed", 0.0)) / n,
            "peak_memory_bytes": stats.get("peak_bytes_in_use"), "geoms": len(r.types),
            **floor_counts(r)}, jax.tree.map(lambda v: v[0], data)


def bench_mujoco(env, single, size: int, frames: int) -> dict:
    import mujoco

    m = env.mj_model
    md = mujoco.MjData(m)
    md.qpos[:], md.mocap_pos[:], md.mocap_quat[:] = (np.asarray(single.qpos), np.asarray(single.mocap_pos),
                                                     np.asarray(single.mocap_quat))
    mujoco.mj_forward(m, md)
    gl = os.environ.get("MUJOCO_GL", "default")
    try:
        with mujoco.Renderer(m, size, size) as mr:
            mr.update_scene(md, "third_person")
            mr.render()
            t0 = time.perf_counter()
            for _ in range(frames):
                mr.update_scene(md, "third_person")
                mr.render()
            t = time.perf_counter() - t0
        return {"size": size, "frames_per_s": frames / t, "gl": gl}
    except Exception as e:  # noqa: BLE001 - reported in the JSON, the JAX numbers still stand
        return {"size": size, "frames_per_s": None, "error": f"{type(e).__name__}: {e}", "gl": gl}
