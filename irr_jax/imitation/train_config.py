"""The imitation training run's config (`irr_jax.imitation.train.train`): epochs, budget, loss weights, seeds."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    epochs: int = 40  # upper bound; time_budget_s usually ends the run
    time_budget_s: float = 1500.0  # stop after the epoch that crosses it (0: no limit)
    batch_size: int = 64
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 200
    shift_px: int = 4  # random-shift augmentation
    offset_weight: float = 1.0  # weight of the goal-offset L1 (units of 0.1 m) beside the action L1
    gripper_weight: float = 1.0  # the gripper channel's L1 weight in the training loss (its open/close events are
    #                              rare rows: a release is a step or two per demo)
    control_noise_m: float = 0.0  # act_on_offsets: control learns from the labels + N(0, this) (m; rad for yaw);
    #                                 0: from perception's predictions on the training images
    val_sessions: tuple[int, ...] = (4,)
    max_episodes: int | None = None  # use only the first N training episodes (data-efficiency curve)
    val_every: int = 1  # epochs between validation passes (and checkpoints); the last epoch always validates
    steps: int = 0  # > 0: this many gradient steps whatever the data size (epochs set from it, about 8 validation
    #                 passes, no time budget): the same budget at every point of a data-efficiency curve
    encoder_lr_scale: float = 1.0  # the encoder's learning rate as a fraction of the head's (a pretrained backbone
    #                                fine-tuned gently: OFT fine-tunes its backbone too, 0 would freeze it)
    successful_only: bool = True
    seed: int = 0

    def validate(self) -> TrainConfig:
        if self.batch_size < 1 or self.epochs < 1 or self.val_every < 1:
            raise ValueError(f"batch_size ({self.batch_size}), epochs ({self.epochs}) and val_every "
                             f"({self.val_every}) must be >= 1")
        if not self.gripper_weight > 0:
            raise ValueError(f"gripper_weight must be > 0, got {self.gripper_weight}")
        if not 0.0 <= self.encoder_lr_scale <= 1.0:
            raise ValueError(f"encoder_lr_scale must be in [0, 1], got {self.encoder_lr_scale}")
        if self.steps < 0:
            raise ValueError(f"steps must be >= 0 (0: epochs and the time budget decide), got {self.steps}")
        if self.max_episodes is not None and self.max_episodes < 1:
            raise ValueError(f"max_episodes must be >= 1, got {self.max_episodes}")
        return self
