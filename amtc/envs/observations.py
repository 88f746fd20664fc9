"""Observation spaces and builders shared by the single-agent env and the teacher-student game.

- Teacher: ``state`` float32 (7,) [x, y, roll/pi, pitch/pi, yaw/pi, vx, vy] and ``occupancy``
  uint8 (2, 75, 75) [car, obstacles].
- Student: ``state`` float32 (9,), the teacher's seven values then the goal [gx, gy], and
  ``occupancy`` uint8 (3, 75, 75) [car, obstacles, goal disc].

The game's shared formats (one space for every agent) pad these; see
:mod:`amtc.envs.shared_observations`.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from amtc.envs.car import ACTION_HIGH, ACTION_LOW
from amtc.envs.layouts import MAP_HALF
from amtc.envs.raster import MAP_PIXELS
from amtc.envs.world import CarWorld

_SPEED_BOUND = 50.0
_STATE_LOW = np.array([-MAP_HALF, -MAP_HALF, -1, -1, -1, -_SPEED_BOUND, -_SPEED_BOUND], np.float32)
_STATE_HIGH = -_STATE_LOW


def action_space() -> spaces.Box:
    """[throttle in [0, 1], steer in [-0.6, 0.6] rad]."""
    return spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)


def teacher_space() -> spaces.Dict:
    return spaces.Dict(
        {
            "state": spaces.Box(_STATE_LOW, _STATE_HIGH, dtype=np.float32),
            "occupancy": spaces.Box(0, 1, (2, MAP_PIXELS, MAP_PIXELS), dtype=np.uint8),
        }
    )


def student_space() -> spaces.Dict:
    goal_low = np.full(2, -MAP_HALF, np.float32)
    return spaces.Dict(
        {
            "state": spaces.Box(
                np.concatenate([_STATE_LOW, goal_low]),
                np.concatenate([_STATE_HIGH, -goal_low]),
                dtype=np.float32,
            ),
            "occupancy": spaces.Box(0, 1, (3, MAP_PIXELS, MAP_PIXELS), dtype=np.uint8),
        }
    )


def _bounded(state: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Keep a state inside its space even in a physics blow-up (speeds are clipped)."""
    return np.clip(state, low, high)


def teacher_observation(world: CarWorld) -> dict[str, np.ndarray]:
    return {
        "state": _bounded(world.state(), _STATE_LOW, _STATE_HIGH),
        "occupancy": world.occupancy(),
    }


def student_observation(
    world: CarWorld, goal: tuple[float, float], goal_radius: float = 1.0
) -> dict[str, np.ndarray]:
    state = _bounded(world.state(), _STATE_LOW, _STATE_HIGH)
    goal_array = np.clip(np.asarray(goal, np.float32), -MAP_HALF, MAP_HALF)
    return {
        "state": np.concatenate([state, goal_array]),
        "occupancy": world.occupancy(goal, goal_radius),
    }
