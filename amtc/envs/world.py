"""The resettable PyBullet car world: arena, car, obstacle layouts, exact snapshots, observations.

No agents and no rewards live here; the games in :mod:`amtc.envs.goal_reaching` and
:mod:`amtc.envs.teacher_student_v0` are built on top of it.

- Physics: one PyBullet DIRECT client per instance, every call with its ``physicsClientId``, so
  many worlds can share a process. Gravity -10 m/s², time step 1/30 s, one physics step per
  :meth:`CarWorld.step`.
- Arena: a floor and four walls around the free space ``|x|, |y| < 11`` m.
- Obstacles: static axis-aligned boxes (mass 0). The bodies are made once and reused; a new
  layout moves them, and boxes a layout does not use are parked below the floor. Layouts with
  box sizes of their own (``reset(options={"layout": ...})``) add bodies of those sizes; once
  more than ``SPARE_BODIES`` bodies are unused by both the current layout and the world's own
  ``layout``, they are removed, so the body count (and the cost of a step) stays bounded.
- Layouts (``layout=``): ``"random"`` (:class:`~amtc.envs.layouts.RandomLayout` defaults: five
  2 x 2 m boxes, redrawn at every reset), a :class:`~amtc.envs.layouts.RandomLayout` of your own,
  ``"racetrack"`` (a fixed loop, held out for evaluation), ``"empty"``, or a list of boxes.
- Reset: the car is set at rest on the floor at a point of the free space at least
  ``spawn_margin`` from every wall and box, heading uniform in [-pi, pi).
- Snapshots: :meth:`CarWorld.snapshot` captures the whole physical state (PyBullet's
  ``saveState``) and the layout; :meth:`CarWorld.restore` puts it back, after which the same
  actions replay bit-identically. The car's controller keeps no state of its own.
- Observations: :meth:`CarWorld.state` and :meth:`CarWorld.occupancy` (see :mod:`amtc.envs.raster`).
- Randomness: one ``numpy.random.Generator``, seeded through ``reset(seed=...)``.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from amtc.envs import layouts, raster
from amtc.envs.car import Car, check_action, load_data_path
from amtc.envs.layouts import ARENA_HALF, WALL_THICKNESS, Box, Layout, RandomLayout
from amtc.envs.quiet_import import import_quietly
from amtc.envs.reachability import draw_reachable_goal
from amtc.envs.rendering import STUDENT_PATH, draw_top_down
from amtc.envs.worlds import check_reset_options

p = import_quietly("pybullet")

GRAVITY = -10.0
TIME_STEP = 1.0 / 30.0
BOX_HEIGHT = 1.0
_PARKED = (0.0, 0.0, -10.0)
SPARE_BODIES = 32
"""Unused box bodies a world keeps for layouts that come back, before it removes them."""

LAYOUT_NAMES = ("random", "racetrack", "empty")


def resolve_layout(spec: Any) -> RandomLayout | Layout:
    """A layout name, a :class:`RandomLayout` or a list of boxes, as a sampler or a fixed layout."""
    if isinstance(spec, RandomLayout):
        return spec
    if isinstance(spec, str):
        if spec == "random":
            return RandomLayout()
        if spec == "racetrack":
            return layouts.racetrack()
        if spec == "empty":
            return layouts.EMPTY
        raise ValueError(f"layout must be one of {LAYOUT_NAMES}, a RandomLayout or boxes; got {spec!r}")
    try:
        return layouts.as_layout(spec)
    except TypeError as error:
        raise ValueError(f"layout must be a name, a RandomLayout or boxes; got {spec!r}") from error


@dataclass
class Snapshot:
    """A captured world state; hand it to :meth:`CarWorld.restore` of the world that made it."""

    state_id: int
    layout: Layout
    path: list[tuple[float, float]]
    steps: int
    owner: int
    generation: int


def check_seed(seed: Any) -> int | None:
    """``seed`` if it is None or a non-negative integer; else a ``ValueError`` naming it."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
    return seed


def _body_counts(layout: Layout) -> dict[tuple[float, float], int]:
    """How many box bodies of each (size_x, size_y) ``layout`` uses."""
    counts: dict[tuple[float, float], int] = {}
    for box in layout:
        key = (box.size_x, box.size_y)
        counts[key] = counts.get(key, 0) + 1
    return counts


def _remove_state(client: int, state_id: int, alive: list[bool]) -> None:
    if alive[0]:
        p.removeState(state_id, physicsClientId=client)


class CarWorld:
    """A PyBullet arena with one car and static box obstacles."""

    reset_options = ("layout", "pose")

    def __init__(self, layout: Any = "random", spawn_margin: float = 1.0, seed: int | None = None,
                 maps: bool = True):
        if not 0.5 <= spawn_margin < ARENA_HALF:
            raise ValueError(f"spawn_margin must be in [0.5, {ARENA_HALF}), got {spawn_margin}")
        self.layout_source = resolve_layout(layout)
        self.spawn_margin = float(spawn_margin)
        if not isinstance(maps, bool):
            raise ValueError(f"maps must be True or False, got {maps!r}")
        self.maps = maps
        self.rng = np.random.default_rng(check_seed(seed))
        self.client = p.connect(p.DIRECT)
        self._alive = [True]
        load_data_path(self.client)
        p.setGravity(0, 0, GRAVITY, physicsClientId=self.client)
        p.setTimeStep(TIME_STEP, physicsClientId=self.client)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=self.client)
        self._plane = p.loadURDF("plane.urdf", physicsClientId=self.client)
        self._shapes: dict[tuple[float, float, float], tuple[int, int]] = {}
        self._build_walls()
        self._boxes: dict[tuple[float, float], list[int]] = {}
        self.car = Car(self.client)
        self._base_state: int | None = None
        self._generation = 0
        self.layout: Layout = ()
        self._obstacles = raster.obstacle_map(self.layout)
        self._goal_key: tuple[float, float, float] | None = None
        self._goal_channel = np.zeros((raster.MAP_PIXELS, raster.MAP_PIXELS), dtype=np.uint8)
        self.path: list[tuple[float, float]] = []
        self.steps = 0
        source = self.layout_source
        if isinstance(source, RandomLayout):
            self._home_bodies = _body_counts((Box(0.0, 0.0, source.size, source.size),) * source.n_boxes)
        else:
            self._home_bodies = _body_counts(source)
        self._ensure_bodies(())
        self.reset()

    # Construction ---------------------------------------------------------------------------

    def _static_box(self, half_x: float, half_y: float, half_z: float, position) -> int:
        """A static box body. Its shapes are shared by every box of its size: PyBullet cannot
        free a shape once a body has used it, so a shape is made once per size."""
        extents = (half_x, half_y, half_z)
        if extents not in self._shapes:
            collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=extents, physicsClientId=self.client)
            visual = p.createVisualShape(
                p.GEOM_BOX, halfExtents=extents, rgbaColor=[0.5, 0.5, 0.55, 1], physicsClientId=self.client
            )
            self._shapes[extents] = (collision, visual)
        collision, visual = self._shapes[extents]
        return p.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual,
            basePosition=position,
            physicsClientId=self.client,
        )

    def _build_walls(self) -> None:
        half = WALL_THICKNESS / 2
        length = ARENA_HALF + WALL_THICKNESS
        centre = ARENA_HALF + half
        for x, y, hx, hy in (
            (centre, 0, half, length),
            (-centre, 0, half, length),
            (0, centre, length, half),
            (0, -centre, length, half),
        ):
            self._static_box(hx, hy, BOX_HEIGHT / 2, [x, y, BOX_HEIGHT / 2])

    def _ensure_bodies(self, layout: Layout) -> None:
        """Make the box bodies ``layout`` needs; a world whose body set grew saves a new base.

        PyBullet restores a state only into the same set of bodies, so snapshots taken before the
        set grew can no longer be restored (:meth:`restore` says so).
        """
        needed = _body_counts(layout)
        for key, count in self._home_bodies.items():
            needed[key] = max(needed.get(key, 0), count)
        missing = sum(max(count - len(self._boxes.get(key, ())), 0) for key, count in needed.items())
        if not missing and self._base_state is not None:
            return
        spare = sum(len(pool) - needed.get(key, 0) for key, pool in self._boxes.items())
        if missing and spare + missing > SPARE_BODIES:
            self._remove_spare_bodies(needed)
        for key, count in needed.items():
            pool = self._boxes.setdefault(key, [])
            while len(pool) < count:
                pool.append(self._static_box(key[0] / 2, key[1] / 2, BOX_HEIGHT / 2, _PARKED))
        self._save_base()

    def _remove_spare_bodies(self, needed: dict[tuple[float, float], int]) -> None:
        """Remove the box bodies beyond ``needed``."""
        for key in list(self._boxes):
            pool = self._boxes[key]
            keep = needed.get(key, 0)
            for body in pool[keep:]:
                p.removeBody(body, physicsClientId=self.client)
            del pool[keep:]
            if not pool:
                del self._boxes[key]

    def _save_base(self) -> None:
        """The state every reset starts from: boxes parked, the car settled at the origin."""
        if self._base_state is not None:
            p.removeState(self._base_state, physicsClientId=self.client)
        for pool in self._boxes.values():
            for body in pool:
                p.resetBasePositionAndOrientation(body, _PARKED, [0, 0, 0, 1], physicsClientId=self.client)
        self.layout = ()
        self.car.place(0.0, 0.0, 0.0)
        self._base_state = p.saveState(physicsClientId=self.client)
        self._generation += 1

    def _place_layout(self, layout: Layout) -> None:
        """Move the box bodies to ``layout`` and park the rest (bodies must exist)."""
        used: dict[tuple[float, float], int] = {}
        for box in layout:
            key = (box.size_x, box.size_y)
            index = used.get(key, 0)
            p.resetBasePositionAndOrientation(
                self._boxes[key][index], [box.x, box.y, BOX_HEIGHT / 2], [0, 0, 0, 1],
                physicsClientId=self.client,
            )
            used[key] = index + 1
        for key, pool in self._boxes.items():
            for body in pool[used.get(key, 0):]:
                p.resetBasePositionAndOrientation(body, _PARKED, [0, 0, 0, 1], physicsClientId=self.client)
        if layout != self.layout:
            self.layout = layout
            self._obstacles = raster.obstacle_map(layout)

    def _next_layout(self) -> Layout:
        if isinstance(self.layout_source, RandomLayout):
            return self.layout_source.sample(self.rng)
        return self.layout_source

    # Episode ---------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """Start afresh: a new layout (from the sampler) and a new spawn, the car at rest.

        ``options`` may hold ``layout`` (boxes, replacing the sampler for this reset) and ``pose``
        ``(x, y, yaw)`` (checked to be in free space with ``spawn_margin``).
        """
        options = check_reset_options(options, self.reset_options)
        if seed is not None:
            self.rng = np.random.default_rng(check_seed(seed))
        self._check_alive()
        layout = resolve_layout(options["layout"]) if "layout" in options else self._next_layout()
        if isinstance(layout, RandomLayout):
            layout = layout.sample(self.rng)
        if "pose" in options:
            x, y, yaw = self._check_pose(options["pose"], layout)
        else:
            x, y = layouts.sample_free_point(layout, self.rng, self.spawn_margin)
            yaw = float(self.rng.uniform(-math.pi, math.pi))
        self._ensure_bodies(layout)
        p.restoreState(self._base_state, physicsClientId=self.client)
        self._place_layout(layout)
        self.car.place(x, y, yaw)
        self._refresh()
        self.path = [(x, y)]
        self.steps = 0

    def place(self, x: float, y: float, heading: float) -> None:
        """Put the car at rest at (x, y) heading ``heading`` (rad), on the current layout: a start
        moved off the snapshot it was restored from (the game's ``start_noise``)."""
        self._check_alive()
        x, y, yaw = self._check_pose((x, y, heading), self.layout)
        self.car.place(x, y, yaw)
        self._refresh()
        self.path = [(x, y)]

    @property
    def heading(self) -> float:
        """The car's yaw (rad)."""
        return self._pose[4]

    def _check_pose(self, pose: Sequence[float], layout: Layout) -> tuple[float, float, float]:
        try:
            x, y, yaw = (float(v) for v in pose)
        except (TypeError, ValueError) as error:
            raise ValueError(f"pose must be (x, y, yaw), got {pose!r}") from error
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError(f"pose must be finite, got {pose!r}")
        if layouts.clearance(layout, x, y) < self.spawn_margin:
            raise ValueError(
                f"pose ({x}, {y}) is not in free space with spawn_margin {self.spawn_margin} m"
            )
        return x, y, yaw

    def step(self, action) -> np.ndarray:
        """Apply [throttle, steer] for one physics step; returns the action as clipped."""
        self._check_alive()
        clipped = check_action(action)
        self.car.apply(clipped)
        p.stepSimulation(physicsClientId=self.client)
        self._refresh()
        self.steps += 1
        self.path.append(self.position)
        return clipped

    def _refresh(self) -> None:
        """Read the car's pose once per state change; the observations are built from it."""
        self._pose = self.car.pose()
        self._car_channel: np.ndarray | None = None

    # Snapshots -------------------------------------------------------------------------------

    def snapshot(self) -> Snapshot:
        """Capture the full state; it is freed when the snapshot is garbage-collected."""
        self._check_alive()
        state_id = p.saveState(physicsClientId=self.client)
        snap = Snapshot(state_id, self.layout, list(self.path), self.steps, id(self), self._generation)
        weakref.finalize(snap, _remove_state, self.client, state_id, self._alive)
        return snap

    def restore(self, snapshot: Snapshot) -> None:
        """Put back a state captured by :meth:`snapshot` of this world."""
        self._check_alive()
        if snapshot.owner != id(self):
            raise ValueError("snapshot was taken from another world")
        if snapshot.generation != self._generation:
            raise ValueError("snapshot predates new obstacle bodies in this world; take a new one")
        p.restoreState(snapshot.state_id, physicsClientId=self.client)
        self._place_layout(snapshot.layout)
        self._refresh()
        self.path = list(snapshot.path)
        self.steps = snapshot.steps

    # Saving to disk ---------------------------------------------------------------------------

    def _bullet_bytes(self) -> bytes:
        """The physics state now, as the bytes of a ``.bullet`` file."""
        handle, path = tempfile.mkstemp(suffix=".bullet")
        os.close(handle)
        try:
            p.saveBullet(path, physicsClientId=self.client)
            with open(path, "rb") as file:
                return file.read()
        finally:
            os.unlink(path)

    def _saved_physics(self) -> dict:
        """The physics state now with its SHA-256, which :meth:`load_state_dict` checks."""
        data = self._bullet_bytes()
        return {"bytes": data, "sha256": hashlib.sha256(data).hexdigest()}

    @staticmethod
    def _check_physics(saved: Any, what: str) -> None:
        """Refuse a damaged physics blob before PyBullet reads it (a bad one can crash the process)."""
        ok = (isinstance(saved, dict) and isinstance(saved.get("bytes"), bytes)
              and hashlib.sha256(saved["bytes"]).hexdigest() == saved.get("sha256"))
        if not ok:
            raise ValueError(f"saved world: the physics state of {what} is damaged (checksum mismatch)")

    def _restore_bullet(self, data: bytes) -> None:
        handle, path = tempfile.mkstemp(suffix=".bullet")
        try:
            with os.fdopen(handle, "wb") as file:
                file.write(data)
            p.restoreState(fileName=path, physicsClientId=self.client)
        finally:
            os.unlink(path)

    def state_dict(self, snapshots: Sequence[Snapshot] = ()) -> dict:
        """Everything needed to continue this world exactly in another process.

        ``snapshots`` taken from this world are saved too; :meth:`load_state_dict` returns them
        as new snapshots of the world it loads into, in the same order.
        """
        self._check_alive()
        now = self.snapshot()
        saved_snapshots = []
        for snap in snapshots:
            self.restore(snap)
            saved_snapshots.append({"physics": self._saved_physics(), "layout": snap.layout,
                                    "path": list(snap.path), "steps": snap.steps})
        self.restore(now)
        return {
            "physics": self._saved_physics(),
            "layout": self.layout,
            "path": list(self.path),
            "steps": self.steps,
            "rng": self.rng.bit_generator.state,
            "bodies": {key: len(pool) for key, pool in self._boxes.items()},
            "snapshots": saved_snapshots,
        }

    def load_state_dict(self, state: dict) -> list[Snapshot]:
        """Continue from :meth:`state_dict` (of a world built with the same arguments).

        Every physics blob is checked against its checksum before any is restored, so a damaged
        state raises ``ValueError`` and leaves this world as it was.
        """
        self._check_alive()
        for index, saved in enumerate(state["snapshots"]):
            self._check_physics(saved["physics"], f"snapshot {index}")
        self._check_physics(state["physics"], "the world")
        bodies = {key: len(pool) for key, pool in self._boxes.items()}
        if bodies != state["bodies"]:
            raise ValueError(
                f"saved world has obstacle bodies {state['bodies']}, this world {bodies}: "
                "build it with the same layout argument"
            )
        snapshots = []
        for saved in state["snapshots"]:
            self._restore_bullet(saved["physics"]["bytes"])
            self._place_layout(saved["layout"])
            snap = self.snapshot()
            snap.path, snap.steps = list(saved["path"]), saved["steps"]
            snapshots.append(snap)
        self._restore_bullet(state["physics"]["bytes"])
        self._place_layout(state["layout"])
        self._refresh()
        self.path = list(state["path"])
        self.steps = state["steps"]
        self.rng.bit_generator.state = state["rng"]
        return snapshots

    # Observations ----------------------------------------------------------------------------

    @property
    def position(self) -> tuple[float, float]:
        """The car's (x, y): the middle of its rear axle."""
        return self._pose[0], self._pose[1]

    def state(self) -> np.ndarray:
        """float32 [x, y, roll/pi, pitch/pi, yaw/pi, vx, vy] (m, m/s)."""
        x, y, roll, pitch, yaw, vx, vy = self._pose
        return np.array(
            [x, y, roll / math.pi, pitch / math.pi, yaw / math.pi, vx, vy], dtype=np.float32
        )

    def occupancy(self, goal: tuple[float, float] | None = None, goal_radius: float = 1.0) -> np.ndarray:
        """uint8 (2, 75, 75) [car, obstacles], or (3, 75, 75) [car, obstacles, goal] with a goal;
        all zeros in a world built with ``maps=False`` (for learners that read the state alone,
        drawing the car every step was the largest cost of an observation)."""
        channels = 2 if goal is None else 3
        if not self.maps:
            return np.zeros((channels, raster.MAP_PIXELS, raster.MAP_PIXELS), dtype=np.uint8)
        if self._car_channel is None:
            x, y, _, _, yaw, _, _ = self._pose
            self._car_channel = np.zeros((raster.MAP_PIXELS, raster.MAP_PIXELS), dtype=np.uint8)
            raster.draw_car(self._car_channel, x, y, yaw)
        grid = np.empty((channels, raster.MAP_PIXELS, raster.MAP_PIXELS), dtype=np.uint8)
        grid[0] = self._car_channel
        grid[1] = self._obstacles
        if goal is not None:
            grid[2] = self._goal_disc(goal, goal_radius)
        return grid

    def _goal_disc(self, goal: tuple[float, float], radius: float) -> np.ndarray:
        """The goal channel, drawn once per goal: a goal stays fixed for a whole attempt, and
        its disc costs more than the rest of the map."""
        key = (float(goal[0]), float(goal[1]), float(radius))
        if key != self._goal_key:
            self._goal_channel = np.zeros((raster.MAP_PIXELS, raster.MAP_PIXELS), dtype=np.uint8)
            raster.draw_disc(self._goal_channel, key[0], key[1], key[2])
            self._goal_key = key
        return self._goal_channel

    def touching(self) -> bool:
        """Whether the car touches a wall or a box after the last step (PyBullet's contact points of
        that step): a collision, for evaluation's records; nothing in the game reads it."""
        contacts = p.getContactPoints(bodyA=self.car.body, physicsClientId=self.client)
        return any(contact[2] != self._plane for contact in contacts)

    def clearance(self, x: float, y: float) -> float:
        """Distance from a point to the nearest wall or box of the current layout."""
        return layouts.clearance(self.layout, x, y)

    def sample_free_point(self, margin: float) -> tuple[float, float]:
        """A point of the current layout's free space, ``margin`` clear, from the world's rng."""
        return layouts.sample_free_point(self.layout, self.rng, margin)

    def draw_goal(self, rng: np.random.Generator, start: Sequence[float], margin: float, low: float,
                  high: float | None) -> tuple[float, float] | None:
        """One try at a free goal ``low`` to ``high`` m from ``start`` and reachable from it, on the
        current layout (:func:`amtc.envs.reachability.draw_reachable_goal`); None when it fails."""
        return draw_reachable_goal(self.layout, rng, start, margin, low, high)

    def render(
        self,
        goal: tuple[float, float] | None = None,
        paths: Sequence[tuple[Sequence[tuple[float, float]], tuple[int, int, int]]] | None = None,
        goal_radius: float = 1.0,
        start: tuple[float, float] | None = None,
    ) -> np.ndarray:
        """An RGB top-down picture (480, 480, 3): boxes, the car, the goal and the path so far
        (``start``: where the start is marked, the path's first point unless given)."""
        x, y, _, _, yaw, _, _ = self._pose
        if paths is None:
            paths = [(self.path, STUDENT_PATH)]
        return draw_top_down(
            self.layout, car_pose=(x, y, yaw), goal=goal, goal_radius=goal_radius,
            start=self.path[0] if start is None else start, paths=paths,
        )

    # Lifetime --------------------------------------------------------------------------------

    def _check_alive(self) -> None:
        if not self._alive[0]:
            raise RuntimeError("this CarWorld is closed")

    def close(self) -> None:
        """Disconnect the physics client; safe to call more than once."""
        if self._alive[0]:
            self._alive[0] = False
            p.disconnect(physicsClientId=self.client)

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - a destructor must not raise (at interpreter exit PyBullet may be gone)
            pass


__all__ = ["CarWorld", "Snapshot", "Box", "RandomLayout", "resolve_layout"]
