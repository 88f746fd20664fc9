"""What the games need of a world, and the worlds amtc ships: the car and PointMaze.

A *world* is a resettable simulator of one body moving in a plane, whose position is what a goal
is reached by. The teacher-student game (:mod:`amtc.envs.teacher_student_v0`), the student alone
(:mod:`amtc.envs.goal_reaching`) and evaluation use a world only through :class:`World`, and
read its numbers (spaces, bounds, which state entries are what) from its :class:`WorldSpec`, so
that a world of one's own plugs in beside the two here (``docs/world.md`` says how).

- ``car`` (:class:`amtc.envs.world.CarWorld`, PyBullet): a racing car in an 22 x 22 m arena with
  box obstacles; state [x, y, roll/pi, pitch/pi, yaw/pi, vx, vy]; action [throttle in [0, 1],
  steer in [-0.6, 0.6] rad].
- ``point_maze`` (:class:`amtc.envs.point_maze.PointMazeWorld`, MuJoCo through Gymnasium-Robotics,
  the ``maze`` extra): a ball in a maze; state [x, y, vx, vy]; action a force in [-1, 1]^2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces

from amtc.envs.raster import MAP_PIXELS

WORLDS = ("car", "point_maze")


class World(Protocol):
    """The methods and attributes the games and evaluation use (``CarWorld`` and
    ``PointMazeWorld`` are the two implementations).

    Randomness comes from ``rng`` alone, seeded by ``reset(seed=...)``. After ``restore`` of a
    ``snapshot``, the same actions must give bit-identical states: that is what lets the student
    start exactly where the teacher started."""

    rng: np.random.Generator
    path: list[tuple[float, float]]
    """Positions since the last reset or restore, the first the start."""
    steps: int
    """Steps since the last reset (restored with a snapshot)."""
    layout: Any
    """The world's obstacles as boxes (:class:`amtc.envs.layouts.Box`), for maps, pictures and goals."""
    spawn_margin: float
    """The clearance a start keeps from obstacles (m)."""

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """A new start state: the body at rest at a free point (``options["pose"]`` fixes it)."""

    def step(self, action) -> np.ndarray:
        """Apply one action (a ``ValueError`` naming a bad one, before anything changes)."""

    def place(self, x: float, y: float, heading: float) -> None:
        """Put the body at rest at a free (x, y), heading ``heading`` (rad; ignored without one)."""

    @property
    def heading(self) -> float:
        """The body's heading (rad; 0 for one without)."""

    def snapshot(self) -> Any:
        """The whole physical state, for :meth:`restore`."""

    def restore(self, snapshot: Any) -> None:
        """Put a snapshot of this world back."""

    @property
    def position(self) -> tuple[float, float]:
        """The body's (x, y): what success is decided on."""

    def state(self) -> np.ndarray:
        """float32, the :class:`WorldSpec`'s state entries."""

    def occupancy(self, goal: tuple[float, float] | None = None, goal_radius: float = 1.0) -> np.ndarray:
        """uint8 (2, 75, 75) [body, obstacles], or (3, 75, 75) with the goal's disc."""

    def sample_free_point(self, margin: float) -> tuple[float, float]:
        """A free point ``margin`` clear of obstacles, from ``rng``."""

    def clearance(self, x: float, y: float) -> float:
        """Distance from a point to the nearest obstacle (at most 0 inside one or outside the world)."""

    def draw_goal(self, rng: np.random.Generator, start: Sequence[float], margin: float, low: float,
                  high: float | None) -> tuple[float, float] | None:
        """One try at a free goal ``low`` to ``high`` m from ``start``, reachable from it; None when
        the try fails."""

    def render(self, goal=None, paths=None, goal_radius: float = 1.0, start=None) -> np.ndarray:
        """An RGB top-down picture (480, 480, 3) uint8."""

    def state_dict(self, snapshots: Sequence[Any] = ()) -> dict:
        """The world now (and ``snapshots`` of it) as data, for an exact resume."""

    def load_state_dict(self, state: dict) -> list:
        """Restore :meth:`state_dict`; returns its snapshots, for this world."""

    def close(self) -> None:
        """Free the simulator; safe to call twice."""


@dataclass(frozen=True, eq=False)
class WorldSpec:
    """A world's numbers, for the spaces, the networks and the goals.

    ``state_low`` / ``state_high`` bound the body's state (:meth:`World.state`; an observation is
    clipped to them); ``half_extent`` is half the free space's size along x and y (m), which bounds
    goals and scales the networks' goal features; ``observation_bound`` bounds a goal in the
    student's state (the car's map reaches over its walls); ``heading`` is the index of heading / pi
    in the state (None for a body without one), ``velocity`` the indices of (vx, vy), ``pose_free``
    those of the entries that do not depend on where the body stands or how it heads."""

    name: str
    state_low: np.ndarray
    state_high: np.ndarray
    action_low: np.ndarray
    action_high: np.ndarray
    half_extent: tuple[float, float]
    observation_bound: tuple[float, float]
    heading: int | None
    velocity: tuple[int, int]
    pose_free: tuple[int, ...]
    time_step: float
    """Seconds a step lasts (correlated exploration noise is scaled by it)."""

    @property
    def state_dim(self) -> int:
        """Entries of the teachers' state; the student's has the goal's two more."""
        return len(self.state_low)

    def action_space(self) -> spaces.Box:
        return spaces.Box(self.action_low, self.action_high, dtype=np.float32)

    def teacher_space(self) -> spaces.Dict:
        return spaces.Dict({
            "state": spaces.Box(self.state_low, self.state_high, dtype=np.float32),
            "occupancy": spaces.Box(0, 1, (2, MAP_PIXELS, MAP_PIXELS), dtype=np.uint8),
        })

    def student_space(self) -> spaces.Dict:
        goal_high = np.array(self.observation_bound, np.float32)
        return spaces.Dict({
            "state": spaces.Box(np.concatenate([self.state_low, -goal_high]),
                                np.concatenate([self.state_high, goal_high]), dtype=np.float32),
            "occupancy": spaces.Box(0, 1, (3, MAP_PIXELS, MAP_PIXELS), dtype=np.uint8),
        })

    def teacher_observation(self, world: World) -> dict[str, np.ndarray]:
        return {"state": np.clip(world.state(), self.state_low, self.state_high), "occupancy": world.occupancy()}

    def student_observation(self, world: World, goal: tuple[float, float], goal_radius: float = 1.0
                            ) -> dict[str, np.ndarray]:
        state = np.clip(world.state(), self.state_low, self.state_high)
        high = np.array(self.observation_bound, np.float32)
        return {"state": np.concatenate([state, np.clip(np.asarray(goal, np.float32), -high, high)]),
                "occupancy": world.occupancy(goal, goal_radius)}

    def clamp_goal(self, x: float, y: float, margin: float) -> tuple[float, float]:
        """A point kept ``margin`` inside the world's bounds."""
        limit_x, limit_y = self.half_extent[0] - margin, self.half_extent[1] - margin
        return min(max(x, -limit_x), limit_x), min(max(y, -limit_y), limit_y)


def world_spec(world: str = "car", maze: str = "UMaze") -> WorldSpec:
    """The spec of a world by name (``maze`` for ``point_maze``)."""
    if world == "car":
        from amtc.envs.observations import CAR_SPEC

        return CAR_SPEC
    if world == "point_maze":
        from amtc.envs.point_maze import point_maze_spec

        return point_maze_spec(maze)
    raise ValueError(f"world must be one of {WORLDS}, got {world!r}")


def make_world(world: str = "car", *, layout: Any = "random", maze: str = "UMaze", spawn_margin: float | None = None,
               maps: bool = True, seed: int | None = None) -> tuple[World, WorldSpec]:
    """A world by name and its spec: ``car`` takes ``layout`` and ``spawn_margin`` (1 m),
    ``point_maze`` takes ``maze`` and ``spawn_margin`` (a quarter cell)."""
    if world == "car":
        from amtc.envs.observations import CAR_SPEC
        from amtc.envs.world import CarWorld

        margin = 1.0 if spawn_margin is None else spawn_margin
        return CarWorld(layout=layout, spawn_margin=margin, seed=seed, maps=maps), CAR_SPEC
    if world == "point_maze":
        from amtc.envs.point_maze import PointMazeWorld, point_maze_spec

        margin = 0.25 if spawn_margin is None else spawn_margin
        return PointMazeWorld(maze, seed=seed, maps=maps, spawn_margin=margin), point_maze_spec(maze)
    raise ValueError(f"world must be one of {WORLDS}, got {world!r}")
