"""Gymnasium-Robotics' PointMaze as a resettable world: a force-driven ball in a maze (MuJoCo).

The second domain of amtc, beside :class:`amtc.envs.world.CarWorld`: the teacher drives the ball
through the maze to set a goal, and the student, restored to the exact same MuJoCo state, tries to
reach it. Needs the ``maze`` extra (``pip install -e ".[maze]"``: Gymnasium-Robotics and MuJoCo).

- Physics: Gymnasium-Robotics' own ``PointEnv`` in the maze its ``PointMazeEnv`` builds from the
  maze's map (:data:`MAZES`: ``UMaze``, ``Open``, ``Medium``, ``Large``), stepped as that env steps
  it: the action (a force on x and y, each in [-1, 1]) clipped, the velocity clipped to 5 m/s, one
  MuJoCo step of 0.01 s. The maze's own goal logic is not used. An action that is not 2 finite
  real numbers raises ``ValueError`` before anything changes, as in every world
  (:func:`amtc.envs.worlds.check_world_action`).
- Geometry: the maze is a grid of cells ``maze_size_scaling`` m wide (1 m), walls where its map
  holds 1. :attr:`PointMazeWorld.layout` gives the walls as boxes, so the car's maps, pictures
  and flood-fill reachability serve the maze as they are; free points and reachability use the
  maze's cells (:meth:`PointMazeWorld.sample_free_point`, :meth:`PointMazeWorld.reachable`).
- Reset: the ball at rest at a free point of the maze, drawn from the world's generator (a free
  cell, then a point in its middle half, as the maze's own reset draws it), or at
  ``options["pose"]`` (x, y[, ignored]) when given; ``options["layout"]`` is taken and ignored.
- Snapshots: :meth:`PointMazeWorld.snapshot` copies MuJoCo's whole integration state
  (``mj_getState``: positions, velocities, controls, warm start, time); :meth:`restore` sets it
  back, after which the same actions replay bit-identically.
- Observations: :meth:`state` is float32 [x, y, vx, vy]; :meth:`occupancy` the car's map channels
  over the maze ([ball, walls] or [ball, walls, goal disc]), all zeros with ``maps=False``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from amtc.envs import raster
from amtc.envs.layouts import MAP_HALF, Box, Layout
from amtc.envs.mazes import MAZES
from amtc.envs.quiet_import import import_quietly
from amtc.envs.world import check_seed
from amtc.envs.worlds import (
    MissingExtraError,
    WorldSpec,
    body_maps,
    body_picture,
    check_reset_options,
    check_world_action,
    draw_free_goal,
)

ACTION_LOW, ACTION_HIGH = np.full(2, -1.0, np.float32), np.full(2, 1.0, np.float32)
MAX_SPEED = 5.0
"""PointEnv clips each velocity component to this (m/s)."""
BALL_RADIUS = 0.1
"""The ball's radius in Gymnasium-Robotics' point.xml (m)."""


TIME_STEP = 0.01
"""Seconds of one step: one MuJoCo step of Gymnasium-Robotics' point.xml."""
SCALING = 1.0
"""Side of a maze cell (m): Gymnasium-Robotics' default ``maze_size_scaling``."""


def maze_half_extent(maze: str) -> tuple[float, float]:
    """Half the maze's size along x (its columns) and y (its rows), outer walls included (m)."""
    rows, columns = len(MAZES[maze]), len(MAZES[maze][0])
    return columns * SCALING / 2, rows * SCALING / 2


def point_maze_spec(maze: str = "UMaze") -> WorldSpec:
    """The world's numbers for ``maze``: state [x, y, vx, vy] within the maze and 5 m/s."""
    if maze not in MAZES:
        raise ValueError(f"maze must be one of {', '.join(MAZES)}, got {maze!r}")
    x, y = maze_half_extent(maze)
    high = np.array([x, y, MAX_SPEED, MAX_SPEED], np.float32)
    return WorldSpec(name="point_maze", state_low=-high, state_high=high, action_low=ACTION_LOW,
                     action_high=ACTION_HIGH, half_extent=(x, y), observation_bound=(x, y), heading=None,
                     velocity=(2, 3), pose_free=(), time_step=TIME_STEP, action_meaning="[force x, force y]",
                     map_half=MAP_HALF)


_ACTIONS = point_maze_spec()
"""Every maze's action box (the same in all), for :func:`check_action`."""


def _load_point_maze(maze_map: list[list[int]]):
    try:
        point_maze = import_quietly("gymnasium_robotics.envs.maze.point_maze")
    except ImportError as error:
        raise MissingExtraError('PointMaze needs Gymnasium-Robotics and MuJoCo: pip install -e ".[maze]"') from error
    return point_maze.PointMazeEnv(maze_map=maze_map, continuing_task=True)


def check_action(action) -> np.ndarray:
    """``action`` as float64 (2,), a finite force on x and y, checked as every world checks one
    (:func:`amtc.envs.worlds.check_world_action`); PointEnv clips it to [-1, 1] when applied. The
    error keeps the maze's own wording at its end."""
    try:
        return check_world_action(action, _ACTIONS)
    except ValueError as error:
        raise ValueError(f"{error}; a PointMaze action is 2 finite numbers (force on x and y)") from error


@dataclass
class MazeSnapshot:
    """A captured world state; hand it to :meth:`PointMazeWorld.restore` of the world that made it."""

    physics: np.ndarray
    path: list[tuple[float, float]]
    steps: int
    owner: int


class PointMazeWorld:
    """A ball in one of :data:`MAZES`, resettable to the exact same state."""

    reset_options = ("layout", "pose")
    """``layout`` is taken and ignored (evaluation passes every world its case's; the maze's walls
    are fixed), ``pose`` places the ball."""

    def __init__(self, maze: str = "UMaze", seed: int | None = None, maps: bool = True, spawn_margin: float = 0.25):
        self.spec = point_maze_spec(maze)
        if not isinstance(maps, bool):
            raise ValueError(f"maps must be True or False, got {maps!r}")
        self.maze_name = maze
        self.maze_map = np.array(MAZES[maze], dtype=np.int8)
        self.maps = maps
        self.rng = np.random.default_rng(check_seed(seed))
        self._env = _load_point_maze(MAZES[maze])
        self._point = self._env.point_env
        self.maze = self._env.maze
        self.scaling = float(self.maze.maze_size_scaling)
        if not 0.0 <= spawn_margin < self.scaling / 2:
            raise ValueError(f"spawn_margin must be in [0, {self.scaling / 2}) m, got {spawn_margin}")
        self.spawn_margin = float(spawn_margin)
        import mujoco

        self._mujoco = mujoco
        self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state_size = mujoco.mj_stateSize(self._point.model, self._state_spec)
        self._ground = mujoco.mj_name2id(self._point.model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
        self.free = [(int(r), int(c)) for r, c in zip(*np.nonzero(self.maze_map == 0))]
        self.layout: Layout = tuple(Box(*self.cell_centre((r, c)), self.scaling, self.scaling)
                                    for r, c in zip(*np.nonzero(self.maze_map == 1)))
        self._obstacles = raster.obstacle_map(self.layout)
        self.half_extent = self.spec.half_extent
        """Half the maze's width along x and y (m), outer walls included."""
        self.path: list[tuple[float, float]] = []
        self.steps = 0
        self._closed = False

    # Geometry --------------------------------------------------------------------------------

    def cell_centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        x, y = self.maze.cell_rowcol_to_xy(np.array(cell))
        return float(x), float(y)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """The (row, column) of the free cell that holds a point; None outside the free cells."""
        row, column = (int(v) for v in self.maze.cell_xy_to_rowcol(np.array([x, y])))
        inside = 0 <= row < self.maze_map.shape[0] and 0 <= column < self.maze_map.shape[1]
        return (row, column) if inside and self.maze_map[row, column] == 0 else None

    def sample_free_point(self, margin: float | None = None, rng: np.random.Generator | None = None
                          ) -> tuple[float, float]:
        """A free point: a free cell drawn uniformly, then a point of it at least ``margin`` (default
        the spawn margin, a quarter cell) from its sides, as the maze's own reset draws starts."""
        rng = self.rng if rng is None else rng
        margin = self.spawn_margin if margin is None else margin
        row, column = self.free[int(rng.integers(len(self.free)))]
        x, y = self.cell_centre((row, column))
        reach = max(self.scaling / 2 - margin, 0.0)
        dx, dy = rng.uniform(-reach, reach, size=2)
        return x + float(dx), y + float(dy)

    def reachable(self, start: Sequence[float], goal: Sequence[float]) -> bool:
        """Whether the cells of ``start`` and ``goal`` are joined through free cells (4-neighbours)."""
        first, last = self.cell_of(start[0], start[1]), self.cell_of(goal[0], goal[1])
        if first is None or last is None:
            return False
        seen, queue = {first}, deque([first])
        while queue:
            row, column = queue.popleft()
            if (row, column) == last:
                return True
            for step in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                cell = (row + step[0], column + step[1])
                if cell not in seen and self.cell_of(*self.cell_centre(cell)) == cell:
                    seen.add(cell)
                    queue.append(cell)
        return False

    def draw_goal(self, rng: np.random.Generator, start: Sequence[float], margin: float, low: float,
                  high: float | None) -> tuple[float, float] | None:
        """One try at a goal ``low`` to ``high`` m (straight line) from ``start``, in a free cell
        reachable from the start's: a free point from ``rng`` (``margin`` inside its cell), or None."""
        return draw_free_goal(self, rng, start, min(margin, self.scaling / 2 - 1e-6), low, high)

    # Episode ---------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """The ball at rest at a free point (or at ``options["pose"]``)."""
        self._check_alive()
        pose = check_reset_options(options, self.reset_options).get("pose")
        if check_seed(seed) is not None:
            self.rng = np.random.default_rng(seed)
        x, y = self.sample_free_point() if pose is None else (float(pose[0]), float(pose[1]))
        self.place(x, y)
        self.steps = 0

    def place(self, x: float, y: float, heading: float = 0.0) -> None:
        """Put the ball at rest at (x, y), a free point (it has no heading)."""
        self._check_alive()
        if self.cell_of(x, y) is None:
            raise ValueError(f"pose ({x}, {y}) is not in a free cell of the {self.maze_name} maze")
        qpos = self._point.data.qpos.copy()
        qpos[:2] = (x, y)
        self._point.set_state(qpos, np.zeros_like(self._point.init_qvel))
        self.path = [self.position]

    heading = 0.0
    """The ball has no heading."""

    def step(self, action) -> np.ndarray:
        """Apply ``action`` for one step, as Gymnasium-Robotics' PointEnv does; returns the state."""
        self._check_alive()
        self._point.step(check_action(action))
        self.steps += 1
        self.path.append(self.position)
        return self.state()

    def snapshot(self) -> MazeSnapshot:
        self._check_alive()
        physics = np.empty(self._state_size, dtype=np.float64)
        self._mujoco.mj_getState(self._point.model, self._point.data, physics, self._state_spec)
        return MazeSnapshot(physics, list(self.path), self.steps, id(self))

    def restore(self, snapshot: MazeSnapshot) -> None:
        self._check_alive()
        if snapshot.owner != id(self):
            raise ValueError("this snapshot was taken from another PointMazeWorld")
        self._set_physics(snapshot.physics)
        self.path, self.steps = list(snapshot.path), snapshot.steps

    def _set_physics(self, physics: np.ndarray) -> None:
        self._mujoco.mj_setState(self._point.model, self._point.data, physics, self._state_spec)
        self._mujoco.mj_forward(self._point.model, self._point.data)

    # Saving ----------------------------------------------------------------------------------

    def state_dict(self, snapshots: Sequence[MazeSnapshot] = ()) -> dict:
        """The world now (and ``snapshots`` of it), as plain data, for an exact resume."""
        now = self.snapshot()
        return {"maze": self.maze_name, "rng": self.rng.bit_generator.state,
                "now": {"physics": now.physics.copy(), "path": now.path, "steps": now.steps},
                "snapshots": [{"physics": s.physics.copy(), "path": list(s.path), "steps": s.steps}
                              for s in snapshots]}

    def load_state_dict(self, state: dict) -> list[MazeSnapshot]:
        """Restore :meth:`state_dict`; returns its snapshots, taken anew for this world."""
        if state["maze"] != self.maze_name:
            raise ValueError(f"the saved world is the {state['maze']} maze, this one {self.maze_name}")
        self.rng.bit_generator.state = state["rng"]
        saved = [MazeSnapshot(np.asarray(s["physics"], np.float64).copy(), list(s["path"]), int(s["steps"]), id(self))
                 for s in state["snapshots"]]
        self._set_physics(np.asarray(state["now"]["physics"], np.float64))
        self.path, self.steps = list(state["now"]["path"]), int(state["now"]["steps"])
        return saved

    # Observations ----------------------------------------------------------------------------

    @property
    def position(self) -> tuple[float, float]:
        """The ball's (x, y): what a goal is reached by."""
        qpos = self._point.data.qpos
        return float(qpos[0]), float(qpos[1])

    def state(self) -> np.ndarray:
        """float32 [x, y, vx, vy] (m, m/s)."""
        data = self._point.data
        return np.array([data.qpos[0], data.qpos[1], data.qvel[0], data.qvel[1]], dtype=np.float32)

    def occupancy(self, goal: tuple[float, float] | None = None, goal_radius: float = 0.45) -> np.ndarray:
        """uint8 (2, 75, 75) [ball, walls], or (3, 75, 75) with the goal's disc; the car's map
        geometry (:mod:`amtc.envs.raster`), so the maze sits in the middle of the map."""
        return body_maps(self.position, BALL_RADIUS, self._obstacles, goal, goal_radius, self.maps)

    def touching(self) -> bool:
        """Whether the ball touches a wall after the last step (MuJoCo's contacts, the floor's left out)."""
        data = self._point.data
        ground = self._ground
        return any(ground not in (data.contact[i].geom1, data.contact[i].geom2) for i in range(data.ncon))

    def clearance(self, x: float, y: float) -> float:
        """Distance from a point to the nearest wall cell (negative inside one)."""
        inside = min(box.distance(x, y) for box in self.layout)
        return inside if self.cell_of(x, y) is not None else -1.0

    def render(self, goal=None, paths=None, goal_radius: float = 0.45, start=None) -> np.ndarray:
        """An RGB top-down picture (480, 480, 3) of the maze: walls, the paths, the goal and the ball."""
        return body_picture(self.layout, self.position, BALL_RADIUS, self.half_extent, self.path, goal, paths,
                            goal_radius, start)

    # Lifetime --------------------------------------------------------------------------------

    def _check_alive(self) -> None:
        if self._closed:
            raise RuntimeError("this PointMazeWorld is closed")

    def close(self) -> None:
        """Free the MuJoCo env; safe to call more than once."""
        if not self._closed:
            self._env.close()
            self._closed = True


__all__ = ["MAZES", "PointMazeWorld", "MazeSnapshot", "check_action", "point_maze_spec"]
