"""Self-supervised pretraining of a visual backbone on rendered scenes of the cell (probes of what it encodes:
`irr_jax.benchmarks.backbone_probes`)."""
