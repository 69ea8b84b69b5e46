"""`irr-jax bench_encoder`: the command line of `irr_jax.perf.encoder_speed`, the library that does the work: encoder
throughput in bf16: Flax vs timm (PyTorch, SDPA, torch.compile where it works), JSON."""

from __future__ import annotations

import argparse
import json
import sys

import jax

from irr_jax.cli.bench import emit
from irr_jax.encoders import create
from irr_jax.perf.encoder_speed import bench_flax, bench_torch, bf16_rate, flops_per_image


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small shapes: a smoke run with the same keys in seconds")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "bench encoder")
    if refused_output(args.out, args.overwrite, "file", "a benchmark report"):
        return 2
    if args.quick:
        cases, batches, ref_batch = ["tiny_dinov2", "tiny_dinosiglip"], [2, 4], 4
    else:
        cases, batches, ref_batch = (["dinov2_vits14_reg4", "dinov2_vitl14_reg4", "siglip_so400m14_224",
                                      "dinosiglip_224"], [64, 128, 256, 512], 256)
    rate = bf16_rate()
    report = {"device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
              "bf16_matmul_flops_per_s": rate, "encoders": []}
    for name in cases:
        enc = create(name)
        per = {b: bench_flax(name, b) for b in batches}
        best_b = max(per, key=per.get)
        floor = rate / flops_per_image(enc)
        row = {"encoder": name, "flax_images_per_s": per, "flax_at_batch": per.get(ref_batch),
               "best_batch": best_b, "flax_best_images_per_s": per[best_b], "floor_images_per_s": floor,
               "fraction_of_floor": per[best_b] / floor, "torch": bench_torch(name, ref_batch)}
        if row["torch"].get("images_per_s"):
            row["flax_over_torch"] = row["flax_at_batch"] / row["torch"]["images_per_s"]
        report["encoders"].append(row)
        print(json.dumps(row, default=str), file=sys.stderr, flush=True)  # progress: one row per encoder
    emit(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
