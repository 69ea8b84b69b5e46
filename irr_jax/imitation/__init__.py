"""Imitation: the visual base policy pi_0 trained from demonstrations (`train`, its rows `training_rows`, its config
`train_config`), and DAgger (`relabel`: a learned policy's own states labelled by the operator's law). It sits above
the datasets it reads (`irr_jax.data`) and the policies it trains (`irr_jax.policies`)."""
