"""`irr-jax bench_env`: the command line of `irr_jax.perf.env_speed`, the library that does the work: env throughput:
control and physics steps/s and compile time, MJX vs MuJoCo C, printed as JSON."""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax

from irr_jax.cli.bench import emit
from irr_jax.perf.env_speed import bench, device_ceilings, peak_memory_bytes, step_cost


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="tiny CPU run with the same JSON keys")
    ap.add_argument("--envs", default="1024,4096,8192,16384", help="MJX batch sizes, comma-separated")
    ap.add_argument("--mujoco-envs", default="1024,4096", help="MuJoCo C batch sizes, comma-separated")
    ap.add_argument("--steps", type=int, default=20, help="control steps timed per run")
    ap.add_argument("--variants", action="store_true", help="also sweep solver iterations / sim_dt at 4096")
    ap.add_argument("--out", help="write the JSON here too")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "bench env")
    if refused_output(args.out, args.overwrite, "file", "a benchmark report"):
        return 2
    if args.quick:
        envs, mj_envs, steps = [4], [4], 2
    else:
        envs = [int(v) for v in args.envs.split(",")]
        mj_envs = [int(v) for v in args.mujoco_envs.split(",")]
        steps = args.steps
    report = {"device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
              "host_cores": os.cpu_count(), "mjx": [], "mujoco": [], "variants": []}
    report["ceilings"] = device_ceilings()
    for n in envs:
        report["mjx"].append(bench("mjx", n, steps))
        report["mjx"][-1]["peak_memory_bytes"] = peak_memory_bytes()
        print(json.dumps(report["mjx"][-1]), file=sys.stderr, flush=True)  # progress: one row per case
    for n in mj_envs:
        report["mujoco"].append(bench("mujoco", n, steps))
        print(json.dumps(report["mujoco"][-1]), file=sys.stderr, flush=True)  # progress: one row per case
    if args.variants and not args.quick:
        for ov in ({"solver_iterations": 4, "solver_ls_iterations": 4}, {"sim_dt": 0.005},
                   {"sim_dt": 0.008, "solver_iterations": 8}):
            report["variants"].append(bench("mjx", 4096, steps, **ov))
            print(json.dumps(report["variants"][-1]), file=sys.stderr, flush=True)  # progress: one row per case
    n_cost = envs[-1]
    cost = step_cost(n_cost, compiled=not args.quick)
    c = report["ceilings"]
    floor_s = max(cost["flops"] / c["fp32_matmul_flops_per_s"], cost["bytes"] / c["copy_bytes_per_s"])
    cost["floor_physics_steps_per_s"] = n_cost / floor_s if floor_s > 0 else None
    report["step_cost"] = cost
    best_mjx = max(r["physics_steps_per_s"] for r in report["mjx"])
    best_mj = max(r["physics_steps_per_s"] for r in report["mujoco"])
    report["summary"] = {
        "best_mjx_physics_steps_per_s": best_mjx, "best_mujoco_physics_steps_per_s": best_mj,
        "mjx_over_mujoco": best_mjx / best_mj,
        "mjx_fraction_of_floor": (best_mjx / cost["floor_physics_steps_per_s"]
                                  if cost["floor_physics_steps_per_s"] else None),
    }
    emit(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
