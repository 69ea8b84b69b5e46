"""Benchmarks for success detectors: labelled terminal windows of the cell, rendered on demand."""

from irr_jax.benchmarks.windows import render_windows, rollout_windows

__all__ = ["render_windows", "rollout_windows"]
