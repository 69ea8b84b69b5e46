"""`irr-jax bench_render`: the command line of `irr_jax.perf.render_speed`, the library that does the work: renderer
throughput: frames/s at 64^2 / 96^2 / 128^2 / 224^2, the ratio to the counted floor and to MuJoCo's own."""

from __future__ import annotations

import argparse
import os
import sys

import jax

from irr_jax.cli.bench import emit
from irr_jax.envs import make
from irr_jax.perf.render_speed import bench_jax, bench_mujoco, ceilings

DESCRIPTION = (  # the library's own summary: what --help says first
    'Renderer throughput: frames/s at 64^2 / 96^2 / 128^2 / 224^2, the ratio to the counted floor and to '
    "MuJoCo's own")


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--quick", action="store_true", help="4 envs at 32^2 (a smoke run with the same keys)")
    ap.add_argument("--sizes", default="64,96,128,224", help="square image sizes, px")
    ap.add_argument("--envs", default="16", help="batch sizes (envs rendered per call)")
    ap.add_argument("--reps", type=int, default=7, help="timed calls per case (median)")
    ap.add_argument("--mujoco-frames", type=int, default=100, help="frames MuJoCo's own renderer draws (its rate)")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "bench render")
    if refused_output(args.out, args.overwrite, "file", "a benchmark report"):
        return 2
    sizes = [32] if args.quick else [int(s) for s in args.sizes.split(",")]
    envs = [4] if args.quick else [int(s) for s in args.envs.split(",")]
    reps, mj_frames = (3, 5) if args.quick else (args.reps, args.mujoco_frames)
    env = make("cube_to_container")
    c = ceilings(reps)
    report = {"device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
              "cpu_threads": os.cpu_count(), "ceilings": c, "jax": [], "mujoco": []}
    for size in sizes:
        for n in envs:
            r, single = bench_jax(env, n, size, reps)
            t_flops = r["flops_per_frame"] / c["fp32_elementwise_flops_per_s"]
            t_bytes = r["bytes_per_frame"] / c["copy_bytes_per_s"]
            r["floor_frames_per_s"] = 1.0 / max(t_flops, t_bytes)
            r["floor_bound"] = "compute" if t_flops >= t_bytes else "memory"
            r["fraction_of_floor"] = r["frames_per_s"] / r["floor_frames_per_s"]
            report["jax"].append(r)
            print(f"{size}^2 x {n}: {r['frames_per_s']:.1f} frames/s, {r['fraction_of_floor']:.0%} of the "
                  f"{r['floor_bound']} floor", file=sys.stderr, flush=True)
        report["mujoco"].append(bench_mujoco(env, single, size, mj_frames))
    summary = {}
    for size in sizes:
        best = max((r for r in report["jax"] if r["size"] == size), key=lambda r: r["frames_per_s"])
        mj = next(m["frames_per_s"] for m in report["mujoco"] if m["size"] == size)
        summary[f"{size}px"] = {"jax_frames_per_s": best["frames_per_s"], "envs": best["envs"],
                                "fraction_of_floor": best["fraction_of_floor"], "floor_bound": best["floor_bound"],
                                "mujoco_frames_per_s": mj, "ratio_to_mujoco": best["frames_per_s"] / mj if mj else None}
    report["summary"] = summary
    emit(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
