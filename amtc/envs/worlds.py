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

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces

BUILT_IN = ("car", "point_maze")
MAP_PIXELS = 75
"""Side of every world's maps (:data:`amtc.envs.raster.MAP_PIXELS`; here too, so naming a world in
a config loads no simulator)."""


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

    def touching(self) -> bool:
        """Whether the body touches an obstacle after the last step (evaluation's collision records)."""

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


WorldFactory = Callable[..., World]
"""Builds a world: called with ``maps`` (bool), ``seed`` (int or None) and ``spawn_margin`` (m, or
None for the world's own default)."""

_REGISTERED: dict[str, tuple[WorldFactory, WorldSpec]] = {}


def register_world(name: str, make: WorldFactory, spec: WorldSpec) -> None:
    """Make a world of one's own playable by name: ``teacher_student_v0.env(world=name)``,
    ``GoalReaching-v0`` and ``game.world: name`` (in the process that registered it)."""
    if not isinstance(name, str) or not name or name in BUILT_IN:
        raise ValueError(f"a world's name must be a new non-empty string (not {', '.join(BUILT_IN)}), got {name!r}")
    if not isinstance(spec, WorldSpec):
        raise ValueError(f"spec must be a WorldSpec, got {type(spec).__name__}")
    _REGISTERED[name] = (make, spec)


def world_names() -> tuple[str, ...]:
    """The worlds that can be played: the built-in ones and those registered."""
    return (*BUILT_IN, *_REGISTERED)


def _check_name(world: str) -> None:
    if world not in world_names():
        raise ValueError(f"world must be one of {world_names()}, got {world!r}")


def has_heading(world: str, maze: str = "UMaze") -> bool:
    """Whether the world's body has a heading (the car's yaw), without building it or its spec's
    simulator."""
    _check_name(world)
    if world in BUILT_IN:
        return world == "car"
    return _REGISTERED[world][1].heading is not None


def world_spec(world: str = "car", maze: str = "UMaze") -> WorldSpec:
    """The spec of a world by name (``maze`` for ``point_maze``)."""
    _check_name(world)
    if world == "car":
        from amtc.envs.observations import CAR_SPEC

        return CAR_SPEC
    if world == "point_maze":
        from amtc.envs.point_maze import point_maze_spec

        return point_maze_spec(maze)
    return _REGISTERED[world][1]


def make_world(world: str = "car", *, layout: Any = "random", maze: str = "UMaze", spawn_margin: float | None = None,
               maps: bool = True, seed: int | None = None) -> tuple[World, WorldSpec]:
    """A world by name and its spec: ``car`` takes ``layout`` and ``spawn_margin`` (1 m),
    ``point_maze`` takes ``maze`` and ``spawn_margin`` (a quarter cell), a registered world
    ``spawn_margin``."""
    spec = world_spec(world, maze)
    if world == "car":
        from amtc.envs.world import CarWorld

        margin = 1.0 if spawn_margin is None else spawn_margin
        return CarWorld(layout=layout, spawn_margin=margin, seed=seed, maps=maps), spec
    if world == "point_maze":
        from amtc.envs.point_maze import PointMazeWorld

        margin = 0.25 if spawn_margin is None else spawn_margin
        return PointMazeWorld(maze, seed=seed, maps=maps, spawn_margin=margin), spec
    return _REGISTERED[world][0](maps=maps, seed=seed, spawn_margin=spawn_margin), spec


def draw_free_goal(world, rng: np.random.Generator, start: Sequence[float], margin: float, low: float,
                   high: float | None) -> tuple[float, float] | None:
    """One try at a goal for :meth:`World.draw_goal`, for a world whose ``sample_free_point(margin,
    rng)`` draws from a given generator and whose ``reachable(start, goal)`` decides reachability:
    a free point, kept when it lies ``low`` to ``high`` m (straight line) from ``start`` and is
    reachable from it."""
    goal = world.sample_free_point(margin, rng)
    distance = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
    ok = low <= distance and (high is None or distance <= high) and world.reachable(start, goal)
    return goal if ok else None


def body_maps(position: tuple[float, float], body_radius: float, obstacles: np.ndarray, goal=None,
              goal_radius: float = 1.0, maps: bool = True) -> np.ndarray:
    """The maps of a round body (:meth:`World.occupancy`): [body, obstacles], or with ``goal`` also
    its disc, on the car's raster; all zeros without ``maps``. ``obstacles`` is the world's
    obstacle channel, drawn once (:func:`amtc.envs.raster.obstacle_map`)."""
    from amtc.envs import raster

    grid = np.zeros((2 if goal is None else 3, MAP_PIXELS, MAP_PIXELS), np.uint8)
    if maps:
        raster.draw_disc(grid[0], position[0], position[1], body_radius)
        grid[1] = obstacles
        if goal is not None:
            raster.draw_disc(grid[2], float(goal[0]), float(goal[1]), goal_radius)
    return grid


def body_picture(layout, position: tuple[float, float], body_radius: float, half_extent: tuple[float, float],
                 path, goal=None, paths=None, goal_radius: float = 1.0, start=None) -> np.ndarray:
    """A round body's top-down picture (:meth:`World.render`), the world's walls and boxes in
    ``layout``, zoomed to its ``half_extent``; ``paths`` default to ``path`` in the student's colour."""
    from amtc.envs.rendering import STUDENT_PATH, draw_top_down

    extent = max(half_extent)
    return draw_top_down(layout, goal=goal, goal_radius=goal_radius, start=path[0] if start is None else start,
                         paths=[(path, STUDENT_PATH)] if paths is None else paths,
                         extent=extent, floor=extent, ball=(position[0], position[1], body_radius))


class PlanarWorld:
    """A base for a world of one's own: all but the physics, for a body in a rectangle of
    ``spec.half_extent`` with the boxes of ``layout`` (none by default).

    A subclass implements ``place(x, y, heading)`` (the body at rest there, ``path`` restarted),
    ``step(action)``, ``snapshot()`` / ``restore(snapshot)``, ``position`` and ``state()``; it
    overrides ``reachable(start, goal)`` when obstacles can cut a goal off (every free goal is
    reachable here). The rest is here: seeded resets at free points, free points and clearance,
    goal drawing, maps and pictures (the car's raster), ``state_dict`` from ``snapshot``.
    """

    layout: tuple = ()
    heading = 0.0
    BODY_RADIUS = 0.1
    """How large the body is drawn on the maps and pictures (m)."""

    def __init__(self, spec: WorldSpec, maps: bool = True, seed: int | None = None, spawn_margin: float | None = None):
        self.spec, self.maps = spec, maps
        self.spawn_margin = 0.3 if spawn_margin is None else float(spawn_margin)
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        self.reset()

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        pose = (options or {}).get("pose")
        x, y = self.sample_free_point(self.spawn_margin) if pose is None else (float(pose[0]), float(pose[1]))
        self.place(x, y, 0.0 if pose is None or len(pose) < 3 else float(pose[2]))
        self.steps = 0

    def clearance(self, x: float, y: float) -> float:
        walls = min(self.spec.half_extent[0] - abs(x), self.spec.half_extent[1] - abs(y))
        return min([walls, *(box.distance(x, y) for box in self.layout)])

    def sample_free_point(self, margin: float, rng: np.random.Generator | None = None) -> tuple[float, float]:
        rng = self.rng if rng is None else rng
        for _ in range(10_000):
            x, y = (float(rng.uniform(-h + margin, h - margin)) for h in self.spec.half_extent)
            if self.clearance(x, y) >= margin:
                return x, y
        raise ValueError(f"no free point {margin} m clear of the walls and boxes was found")

    def reachable(self, start: Sequence[float], goal: Sequence[float]) -> bool:
        return True

    def touching(self) -> bool:
        """Whether the body touches an edge or a box: within its drawn radius of one."""
        return self.clearance(*self.position) <= self.BODY_RADIUS

    def draw_goal(self, rng, start, margin, low, high):
        return draw_free_goal(self, rng, start, margin, low, high)

    def occupancy(self, goal=None, goal_radius: float = 1.0) -> np.ndarray:
        return body_maps(self.position, self.BODY_RADIUS, self._obstacle_map(), goal, goal_radius, self.maps)

    def _obstacle_map(self) -> np.ndarray:
        """The obstacle channel of ``layout``, drawn once per layout (maps are taken every step)."""
        from amtc.envs import raster

        if getattr(self, "_drawn", (None, None))[0] is not self.layout:
            self._drawn = (self.layout, raster.obstacle_map(self.layout))
        return self._drawn[1]

    def render(self, goal=None, paths=None, goal_radius: float = 1.0, start=None) -> np.ndarray:
        return body_picture(self.layout, self.position, self.BODY_RADIUS, self.spec.half_extent, self.path,
                            goal, paths, goal_radius, start)

    def state_dict(self, snapshots: Sequence[Any] = ()) -> dict:
        return {"now": self.snapshot(), "rng": self.rng.bit_generator.state, "snapshots": list(snapshots)}

    def load_state_dict(self, state: dict) -> list:
        self.restore(state["now"])
        self.rng.bit_generator.state = state["rng"]
        return list(state["snapshots"])

    def close(self) -> None:
        """Nothing to free unless the simulator holds something."""
