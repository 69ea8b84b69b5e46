"""Renderer throughput: frames/s and peak memory at 64^2 / 128^2 / 224^2 for 1024 and 4096 envs, JSON.

    python scripts/bench_render.py --quick                   # tiny CPU version (MuJoCo on OSMesa), same keys
    MUJOCO_GL=egl python scripts/bench_render.py             # GPU, MuJoCo's renderer on EGL side by side

Floor (counted, per frame): FLOPs >= pixels x geoms x passes (primary + shadow) x 30 (the ray's transform into
the geom frame, 18, plus the cheapest intersection test, ~12); bytes >= the outputs written (rgb 3 + depth 4 +
segmentation 4 bytes per pixel). Over the fp32 elementwise rate and the copy bandwidth measured in the same
run; the larger time is the floor. XLA's own cost analysis of the compiled frame is reported beside it.
MuJoCo's renderer (`mujoco.Renderer`, one context, one thread) renders the same states for the ratio.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

if "--quick" in sys.argv:  # MuJoCo picks its GL backend at import: set it before irr_jax imports mujoco
    os.environ.setdefault("MUJOCO_GL", "osmesa")

import jax
import jax.numpy as jnp
import numpy as np
from _report import emit, median_seconds

from irr_jax.envs import make
from irr_jax.envs.render import make_renderer


def ceilings() -> dict:
    x = jax.random.normal(jax.random.PRNGKey(0), (32 * 1024 * 1024,), jnp.float32)
    fma = jax.jit(lambda a: jax.lax.fori_loop(0, 64, lambda i, v: v * 1.0001 + 0.5, a))
    t = median_seconds(fma, x)
    copy = jax.jit(lambda a: a * 1.0001)
    tc = median_seconds(copy, x)
    return {"fp32_elementwise_flops_per_s": 2 * 64 * x.size / t, "copy_bytes_per_s": 2 * x.nbytes / tc}


def bench(env, n: int, size: int, chunk: int) -> dict:
    r = make_renderer(env.mj_model, "third_person", size, size)
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    data = jax.jit(jax.vmap(env.reset))(keys).pipeline_state.data
    chunked = jax.tree.map(lambda x: x.reshape((n // chunk, chunk) + x.shape[1:]), data)
    f = jax.jit(lambda d: jax.lax.map(jax.vmap(r), d))
    t0 = time.perf_counter()
    jax.block_until_ready(f(chunked))
    compile_s = time.perf_counter() - t0
    t = median_seconds(f, chunked)
    single = jax.tree.map(lambda x: x[0], data)
    cost = jax.jit(r).lower(single).compile().cost_analysis()  # fused kernels: bytes really moved
    cost = cost[0] if isinstance(cost, list) else cost
    stats = jax.devices()[0].memory_stats() or {}
    return {"envs": n, "size": size, "chunk": chunk, "seconds": t, "frames_per_s": n / t, "compile_s": compile_s,
            "xla_flops_per_frame": float(cost.get("flops", 0.0)),
            "xla_bytes_per_frame": float(cost.get("bytes accessed", 0.0)),
            "peak_memory_bytes": stats.get("peak_bytes_in_use"), "_data": single, "_renderer": r}


def bench_mujoco(env, single, size: int, frames: int) -> dict:
    import mujoco

    m = env.mj_model
    md = mujoco.MjData(m)
    md.qpos[:], md.mocap_pos[:], md.mocap_quat[:] = (np.asarray(single.qpos), np.asarray(single.mocap_pos),
                                                     np.asarray(single.mocap_quat))
    mujoco.mj_forward(m, md)
    try:
        with mujoco.Renderer(m, size, size) as mr:
            mr.update_scene(md, "third_person")
            mr.render()
            t0 = time.perf_counter()
            for _ in range(frames):
                mr.update_scene(md, "third_person")
                mr.render()
            t = time.perf_counter() - t0
        return {"size": size, "frames_per_s": frames / t, "gl": os.environ.get("MUJOCO_GL", "default")}
    except Exception as e:  # noqa: BLE001 - reported in the JSON, the JAX numbers still stand
        return {"size": size, "frames_per_s": None, "error": f"{type(e).__name__}: {e}",
                "gl": os.environ.get("MUJOCO_GL", "default")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--chunk", type=int, default=256, help="envs rendered per vmapped call inside lax.map")
    ap.add_argument("--out")
    args = ap.parse_args()
    if args.quick:
        sizes, envs, chunk, mj_frames = [32], [4], 4, 5
    else:
        sizes, envs, chunk, mj_frames = [64, 128, 224], [1024, 4096], args.chunk, 200
    env = make("cube_to_container")
    report = {"device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
              "ceilings": ceilings(), "jax": [], "mujoco": []}
    c = report["ceilings"]
    for size in sizes:
        for n in envs:
            r = bench(env, n, size, min(chunk, n))
            single = r.pop("_data")
            r.pop("_renderer")
            ren = make_renderer(env.mj_model, "third_person", size, size)
            passes = 2 if ren.shadows else 1
            r["floor_flops_per_frame"] = size * size * len(ren.geoms) * passes * 30.0
            r["floor_bytes_per_frame"] = size * size * 11.0
            floor = max(r["floor_flops_per_frame"] / c["fp32_elementwise_flops_per_s"],
                        r["floor_bytes_per_frame"] / c["copy_bytes_per_s"])
            r["floor_frames_per_s"] = 1.0 / floor if floor > 0 else None
            r["fraction_of_floor"] = r["frames_per_s"] / r["floor_frames_per_s"] if floor > 0 else None
            report["jax"].append(r)
            print({k: v for k, v in r.items()}, flush=True)
        report["mujoco"].append(bench_mujoco(env, single, size, mj_frames))
    best = {}
    for r in report["jax"]:
        best[r["size"]] = max(best.get(r["size"], 0.0), r["frames_per_s"])
    report["summary"] = {
        f"{s}px": {"jax_frames_per_s": best[s],
                   "mujoco_frames_per_s": next(m["frames_per_s"] for m in report["mujoco"] if m["size"] == s),
                   } for s in best}
    for v in report["summary"].values():
        v["ratio_to_mujoco"] = v["jax_frames_per_s"] / v["mujoco_frames_per_s"] if v["mujoco_frames_per_s"] else None
    emit(report, args.out)


if __name__ == "__main__":
    main()
