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


# RQ4's appearance shifts (`irr-jax nearmiss --shift`, `irr-jax demos --shift`): each about three times the spread
# between the demonstrations' sessions (`irr_jax.data.collect.CollectConfig.session_randomization`: light tilt
# 0.08 rad, intensity 0.85-1.15, camera 1 cm and 0.01 rad, colours 0.03), to show how a bank built from those
# sessions holds up outside them. Appearance only: the physics, and so every label, is unchanged.
SHIFTS: dict[str, RandomizationConfig] = {
    "none": RandomizationConfig(),
    "light": RandomizationConfig(light_dir_std=0.25, light_intensity_range=(0.6, 1.4)),  # rad; multiplier
    "camera": RandomizationConfig(camera_pos_std=0.03, camera_rot_std=0.03),  # m and rad per axis
    "colour": RandomizationConfig(object_color_std=0.1, table_color_std=0.1),  # per channel, additive
}


def shift_randomization(name: str) -> RandomizationConfig:
    """The randomization of appearance shift `name`; ValueError naming the choices."""
    if name not in SHIFTS:
        raise ValueError(f"unknown shift {name!r}; choose from {', '.join(SHIFTS)}")
    return SHIFTS[name]
