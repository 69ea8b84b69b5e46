"""`irr-jax`: one command line for the pipeline (see `irr_jax.cli.main`)."""

from irr_jax.cli.main import COMMANDS, main

__all__ = ["COMMANDS", "main"]
