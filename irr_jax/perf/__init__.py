"""Benchmarks of the pipeline's parts, each a module with `main(argv) -> int` that prints its report (JSON when
piped): `irr-jax bench NAME [flags]` runs one (`irr_jax.perf.bench`)."""
