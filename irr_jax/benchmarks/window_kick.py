"""RQ1's transient matches: the cube rests inside on the window's first frames, then leaves within the window.

    env = WindowKick(make("cube_to_container", camera=True), kick)   # kick(privileged [P]) -> (velocity [3], frame)

The cell's 40 mm walls keep every cube that enters: 0 of 288 windows dropped over a wall entered and left again
(docs/benchmarks.md, "RQ1's transient category"). A transient match therefore needs the leaving to come from
outside the policy, as a bounce off the fingers or a bumped container does on a real cell. This wrapper gives it to
the physics: when the window reaches frame `frame` (1 ... m - 1, drawn per episode), the cube's linear velocity is
set to `velocity` (m/s, world frame) and its angular velocity to zero, once, at the start of that control step;
everything after is simulated. Frames before it show the attempt's real end. The labels stay the simulator's: the
cube in flight or outside on any window frame makes the window a failure (`inside_container` on every frame).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from brax.envs.base import State, Wrapper

from irr_jax.envs.termination import Phase

# privileged state [P] -> (cube velocity [3] m/s, window frame index []; -1: no kick)
KickFn = Callable[[jax.Array], tuple[jax.Array, jax.Array]]


class WindowKick(Wrapper):
    """The env with the cube's velocity set once inside the observation window (see the module docstring)."""

    def __init__(self, env, kick: KickFn):
        super().__init__(env)
        if env.config.window_steps < 2:
            raise ValueError(f"a kick inside the window needs window_steps >= 2 (a frame before it), got "
                             f"{env.config.window_steps}")
        self._kick = kick

    def step(self, state: State, action: jax.Array) -> State:
        cs = state.pipeline_state
        velocity, frame = self._kick(self.env.privileged(state))
        now = (cs.phase == Phase.WINDOW) & (cs.phase_steps == frame) & (frame >= 1)
        dof = self.env.ids.cube_dof
        kicked = cs.data.qvel.at[dof:dof + 3].set(velocity).at[dof + 3:dof + 6].set(0.0)
        data = cs.data.replace(qvel=jnp.where(now, kicked, cs.data.qvel))
        return self.env.step(state.replace(pipeline_state=cs.replace(data=data)), action)
