"""`irr-jax bench_render-variants`: the command line of `irr_jax.perf.render_variants`, the library that does the work:
the renderer's two pass structures side by side on one device: geoms in lax.fori_loops (the default, which a."""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import numpy as np

from irr_jax.cli.bench import emit
from irr_jax.envs import make
from irr_jax.envs.render import make_renderer
from irr_jax.perf.timing import median_seconds

DESCRIPTION = (  # the library's own summary: what --help says first
    "The renderer's two pass structures side by side on one device: geoms in lax.fori_loops (the default, "
    'which a')


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--envs", type=int, default=16, help="envs rendered per call")
    ap.add_argument("--sizes", default="64,224", help="square image sizes, px, comma-separated")
    ap.add_argument("--reps", type=int, default=5, help="timed calls per case (median)")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = parse_args(ap, argv, "bench render-variants")
    if refused_output(args.out, args.overwrite, "file", "a benchmark report"):
        return 2
    env = make("cube_to_container")
    data = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), args.envs)).pipeline_state.data
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        outs = {}
        for unroll in (False, True):
            f = jax.jit(jax.vmap(make_renderer(env.mj_model, "third_person", size, size, unroll=unroll)))
            t0 = time.perf_counter()
            outs[unroll] = jax.tree.map(np.asarray, f(data))
            compile_s = time.perf_counter() - t0
            t = median_seconds(f, data, reps=args.reps)
            rows.append({"size": size, "envs": args.envs, "unroll": unroll, "frames_per_s": args.envs / t,
                         "compile_s": compile_s})
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)  # progress: one row per case
        rows[-1]["segmentation_agreement_with_loops"] = float(
            (outs[True]["segmentation"] == outs[False]["segmentation"]).mean())
    emit({"device": str(jax.devices()[0].device_kind), "rows": rows}, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
