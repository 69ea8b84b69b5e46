"""`irr-jax bench_reward`: the command line of `irr_jax.perf.reward_speed`, the library that does the work: kNN reward
and ablation-grid throughput, printed as JSON."""

from __future__ import annotations

import argparse
import json
import sys

import jax
import numpy as np

from irr_jax.cli.bench import emit
from irr_jax.perf.reward_speed import bench_ablation, bench_knn, matmul_ceiling
from irr_jax.rewards import AblationGrid


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small shapes: a smoke run with the same keys in seconds")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "bench reward")
    if refused_output(args.out, args.overwrite, "file", "a benchmark report"):
        return 2
    if args.quick:
        cases = [(64, 256, 64, 5, None), (256, 1024, 32, 5, 256)]
        abl = (200, 64, 32, AblationGrid(ks=(1, 3), taus=(0.1, 0.2), ms=(1, 3), bank_sizes=(1, 0)))
        ceil_n = 512
    else:
        cases = [(4096, 10_000, 2176, 5, None), (65_536, 100_000, 1024, 5, 8192)]
        abl = (10_000, 1000, 1024, AblationGrid(ks=(1, 3, 5, 10, 20),
                                                 taus=tuple(np.geomspace(0.01, 2.0, 17).round(4)),
                                                 ms=(1, 2, 3), bank_sizes=(1, 10, 100, 0)))
        ceil_n = 8192
    report = {"device": str(jax.devices()[0].device_kind), "platform": jax.default_backend()}
    ceiling = matmul_ceiling(ceil_n)
    report["matmul_ceiling_tflops_fp32_highest"] = ceiling / 1e12
    report["knn"] = []
    for c in cases:
        r = bench_knn(*c)
        r["fraction_of_matmul_ceiling"] = r["tflops"] * 1e12 / ceiling
        report["knn"].append(r)
        print(json.dumps(r), file=sys.stderr, flush=True)  # progress: one row per case
    report["ablation"] = bench_ablation(*abl)
    emit(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
