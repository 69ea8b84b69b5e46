"""`irr-jax bench NAME [FLAGS]`: one of the benchmarks, its report on standard output (JSON when piped or
IRR_JAX_JSON=1, a table on a terminal) and with `--out FILE` as JSON in FILE.

    irr-jax bench reward --quick                # a tiny CPU run with the report's keys (seconds)
    irr-jax bench env --envs 4096 --out env.json    # MJX and MuJoCo C env steps/s (a GPU)
    irr-jax bench learner --quick               # SAC updates/s and env steps/s of the compiled iteration
    irr-jax bench NAME --help                   # that benchmark's flags, units and defaults

Each report counts its floor (FLOPs and bytes) where the benchmark defines one; docs/benchmarks.md holds the
measured numbers and their commands.
"""

from __future__ import annotations

import importlib
import json
import sys

from irr_jax.cli_support import emit_summary, pick_subcommand

BENCHMARKS = {  # name -> (the command's module, what it measures); the measuring code is irr_jax.perf's
    "env": ("irr_jax.cli.bench.env", "control and physics steps/s, MJX vs MuJoCo C"),
    "render": ("irr_jax.cli.bench.render", "renderer frames/s against its counted floor and MuJoCo's renderer"),
    "render-variants": ("irr_jax.cli.bench.render_variants", "the renderer's looped and unrolled passes side by side"),
    "reward": ("irr_jax.cli.bench.reward", "kNN reward and ablation-grid throughput against a matmul ceiling"),
    "encoder": ("irr_jax.cli.bench.encoder", "encoder images/s in bf16, Flax vs timm"),
    "learner": ("irr_jax.cli.bench.learner", "SAC updates/s and env steps/s of the compiled iteration"),
    "multiprocess": ("irr_jax.cli.bench.multiprocess", "N jax.distributed processes against one process on N devices"),
    "scaling": ("irr_jax.cli.bench.scaling", "data-parallel efficiency of the env and the learner over 1..n devices"),
}


def emit(report: dict, out: str | None) -> None:
    """A benchmark's report: `emit_summary` on standard output, and the JSON into `out` when given."""
    emit_summary(report)
    if out:
        with open(out, "w") as f:
            f.write(json.dumps(report, indent=2) + "\n")


def _usage() -> str:
    width = max(map(len, BENCHMARKS))
    rows = "\n".join(f"  {k:<{width}}  {what}" for k, (_, what) in BENCHMARKS.items())
    return f"usage: irr-jax bench NAME [FLAGS] (irr-jax bench NAME --help for its flags)\n\nbenchmarks:\n{rows}\n"


def main(argv: list[str] | None = None) -> int:
    picked = pick_subcommand(list(sys.argv[1:] if argv is None else argv), BENCHMARKS, _usage(), "benchmark")
    if isinstance(picked, int):
        return picked
    name, rest = picked
    prog, sys.argv[0] = sys.argv[0], f"irr-jax bench {name}"
    try:
        return int(importlib.import_module(BENCHMARKS[name][0]).main(rest) or 0)
    finally:
        sys.argv[0] = prog


if __name__ == "__main__":
    sys.exit(main())
