"""Experiment drivers: training runs with validation-layout selection and one final report on the evaluation
layouts (`residual_run`)."""

from irr_jax.experiments.residual_run import RunSchedule, TrainingInterrupted, final_report, train_with_selection

__all__ = ["RunSchedule", "TrainingInterrupted", "final_report", "train_with_selection"]
