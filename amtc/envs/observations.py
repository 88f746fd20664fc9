"""The car's observation spaces and builders, shared by the single-agent env and the game.

- Teacher: ``state`` float32 (7,) [x, y, roll/pi, pitch/pi, yaw/pi, vx, vy] and ``occupancy``
  uint8 (2, 75, 75) [car, obstacles].
- Student: ``state`` float32 (9,), the teacher's seven values then the goal [gx, gy], and
  ``occupancy`` uint8 (3, 75, 75) [car, obstacles, goal disc].

They are :data:`CAR_SPEC`'s (:class:`amtc.envs.worlds.WorldSpec`); another world's come from its
own spec. The game's shared formats (one space for every agent) pad these; see
:mod:`amtc.envs.shared_observations`.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from amtc.envs.car import ACTION_HIGH, ACTION_LOW, ACTION_MEANING
from amtc.envs.layouts import ARENA_HALF, MAP_HALF
from amtc.envs.world import TIME_STEP
from amtc.envs.worlds import World, WorldSpec

_SPEED_BOUND = 50.0
_STATE_LOW = np.array([-MAP_HALF, -MAP_HALF, -1, -1, -1, -_SPEED_BOUND, -_SPEED_BOUND], np.float32)

CAR_SPEC = WorldSpec(
    name="car", state_low=_STATE_LOW, state_high=-_STATE_LOW, action_low=ACTION_LOW, action_high=ACTION_HIGH,
    half_extent=(ARENA_HALF, ARENA_HALF), observation_bound=(MAP_HALF, MAP_HALF), heading=4, velocity=(5, 6),
    pose_free=(2, 3), time_step=TIME_STEP, action_meaning=ACTION_MEANING, map_half=MAP_HALF,
)
"""The car world's numbers: positions within the map (the arena and its walls), speeds within 50 m/s."""


def action_space() -> spaces.Box:
    """[throttle in [0, 1], steer in [-0.6, 0.6] rad]."""
    return CAR_SPEC.action_space()


def teacher_space() -> spaces.Dict:
    return CAR_SPEC.teacher_space()


def student_space() -> spaces.Dict:
    return CAR_SPEC.student_space()


def teacher_observation(world: World) -> dict[str, np.ndarray]:
    """Clipped to the space even in a physics blow-up (speeds are clipped)."""
    return CAR_SPEC.teacher_observation(world)


def student_observation(world: World, goal: tuple[float, float], goal_radius: float = 1.0) -> dict[str, np.ndarray]:
    return CAR_SPEC.student_observation(world, goal, goal_radius)
