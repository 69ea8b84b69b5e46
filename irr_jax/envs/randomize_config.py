"""Configuration of domain randomization (see `irr_jax.envs.randomize`)."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class RandomizationConfig:
    light_dir_std: float = 0.0  # rad, tilt of each light's direction
    light_intensity_range: tuple[float, float] = (1.0, 1.0)  # multiplier of diffuse and ambient light
    camera_pos_std: float = 0.0  # m, per axis
    camera_rot_std: float = 0.0  # rad, per axis (camera frame)
    object_color_std: float = 0.0  # per channel, additive, for the cube and the containers
    table_color_std: float = 0.0  # per channel, additive, for the table top

    @property
    def is_identity(self) -> bool:
        return self == RandomizationConfig()
