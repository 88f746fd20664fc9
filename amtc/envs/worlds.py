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

import contextlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces

BUILT_IN = ("car", "point_maze")
MAP_PIXELS = 75
"""Side of every world's maps (:data:`amtc.envs.raster.MAP_PIXELS`; here too, so naming a world in
a config loads no simulator)."""


class MissingExtraError(ImportError):
    """A world's simulator is not installed (PointMaze without the ``maze`` extra): a user's setup
    to fix, which the commands report in one line."""


class WorldImportError(ImportError):
    """A world module (the config's ``imports``, ``--import``) cannot be imported: a user's to fix,
    which the commands report in one line."""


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

    reset_options: tuple[str, ...]
    """The ``options`` names :meth:`reset` takes (``GoalReaching-v0`` adds ``goal``, and names them
    all when it refuses another); a world without it is trusted to refuse unknown ones itself."""

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """A new start state: the body at rest at a free point (``options["pose"]`` fixes it)."""

    def step(self, action) -> np.ndarray:
        """Apply one action (a ``ValueError`` naming a bad one, before anything changes:
        :func:`check_world_action`)."""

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

    - ``state_low`` / ``state_high`` bound the body's state (:meth:`World.state`; an observation
      is clipped to them).
    - ``half_extent``: half the free space's size along x and y (m), which bounds goals and scales
      the networks' goal features.
    - ``observation_bound``: (x, y) bounds of the goal entries of the student's state and of the
      ``"goal_dict"`` form's achieved and desired goals (they are clipped to it); at least
      ``half_extent`` (the car's is its map's 12 m, over the walls).
    - ``heading``: the index of heading / pi in the state, in [-1, 1] (heading in rad divided by
      pi, not radians); None for a body without one.
    - ``velocity``: the indices of (vx, vy), in the world frame (m/s; the body-frame features
      rotate them by the heading).
    - ``pose_free``: the indices of the entries that depend neither on where the body stands nor on
      how it heads (the car's roll / pi and pitch / pi; the egocentric network keeps only these).
    - ``time_step``: the seconds a step lasts."""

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
    action_meaning: str = ""
    """What the action's entries are, as a bad action's error names them (the car's
    ``"[throttle, steer]"``); empty: the world's name stands in."""
    map_half: float | None = None
    """Half the side of the square the maps cover (m); None: the world's own extent, the larger of
    ``half_extent`` plus one pixel of wall band each side (:meth:`amtc.envs.raster.Raster.around`).
    The car's and the maze's are 12 m."""

    def raster(self):
        """The :class:`amtc.envs.raster.Raster` the world's maps are drawn on (:attr:`map_half`), so
        that relabelled goal discs, map windows and the trial log read the maps as the world drew them."""
        from amtc.envs.raster import Raster  # here: the raster module loads the car's simulator

        return Raster.around(self.half_extent) if self.map_half is None else Raster(float(self.map_half))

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


def check_reset_options(options: dict | None, known: Sequence[str]) -> dict:
    """``options`` as a new dict, after a ``ValueError`` for a name not in ``known`` that lists them all."""
    options = dict(options or {})
    unknown = set(options) - set(known)
    if unknown:
        raise ValueError(f"unknown reset options {sorted(unknown)}; known: {sorted(known)}")
    return options


def check_world_action(action, spec: WorldSpec) -> np.ndarray:
    """``action`` as float64 of the spec's action size, not clipped (each world clips as its
    physics does); one check for every world, so a bad action gets the same ``ValueError`` in all.

    NaN, inf, another shape, and what is not real numbers (strings, booleans, complex numbers,
    objects, dicts) raise, naming the action's entries (:attr:`WorldSpec.action_meaning`).
    """
    return check_action_entries(action, len(spec.action_low), spec.action_meaning or f"(a {spec.name} action)")


def check_action_entries(action, size: int, meaning: str) -> np.ndarray:
    """:func:`check_world_action` for an action of ``size`` entries that ``meaning`` names (for
    a world's own module, which its spec may not be importable from)."""
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError) as error:
        raise ValueError(f"action must be numeric {meaning}, got {action!r}") from error
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"action must be real numbers {meaning}, got {action!r} ({raw.dtype})")
    array = raw.astype(np.float64)
    if array.shape != (size,):
        raise ValueError(f"action must have shape ({size},) {meaning}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"action must be finite, got {array.tolist()}")
    return array


WorldFactory = Callable[..., World]
"""Builds a world: called with ``maps`` (bool), ``seed`` (int or None) and ``spawn_margin`` (m, or
None for the world's own default)."""

_REGISTERED: dict[str, tuple[WorldFactory, WorldSpec]] = {}
_SOURCES: dict[str, str | None] = {}
"""Each registered world's source: what a fresh process imports to register it (a module's name, or
a ``.py`` file's path) for the trainer's worker processes; None for an installed plugin's, which
every process loads itself."""
_PLUGIN_ERRORS: dict[str, str] = {}
"""Entry points that failed to load, by world name, so that asking for one names the failure."""
_IMPORTING: list[str | None] = []
"""The :func:`import_world_module` target being imported (None: a plugin), which registrations
there come from."""
_PLUGINS_LOADED = False

ENTRY_POINT_GROUP = "amtc.worlds"
"""The entry-point group of installed worlds: ``NAME = "package.module"`` (importing it registers
the world NAME) or ``NAME = "package.module:function"`` (called with no arguments to register it)."""


def register_world(name: str, make: WorldFactory, spec: WorldSpec) -> None:
    """Make a world of one's own playable by name: ``teacher_student_v0.env(world=name)``,
    ``GoalReaching-v0``, ``game.world: name`` and :func:`amtc.envs.check.check_world`. A world
    registered by an installed package's :data:`ENTRY_POINT_GROUP` entry point, or in a module the
    config's ``imports`` (``--import``) names, is seen in every process; one registered in a
    script (``__main__``) only in that process."""
    if not isinstance(name, str) or not name or name in BUILT_IN:
        raise ValueError(f"a world's name must be a new non-empty string (not {', '.join(BUILT_IN)}), got {name!r}")
    if not isinstance(spec, WorldSpec):
        raise ValueError(f"spec must be a WorldSpec, got {type(spec).__name__}")
    if not callable(make):
        raise ValueError(f"make must build the world (a class or function), got {type(make).__name__}")
    _REGISTERED[name] = (make, spec)
    _SOURCES[name] = _IMPORTING[-1] if _IMPORTING else _module_of(make)
    _PLUGIN_ERRORS.pop(name, None)


SCRIPT = "__main__"
"""The source of a world registered where no other process can import it from (a script, an exec)."""


def _module_of(make: WorldFactory) -> str:
    """The importable module ``make`` is defined in, or :data:`SCRIPT`."""
    module = getattr(make, "__module__", None)
    if module is None or module == SCRIPT or not getattr(sys.modules.get(module), "__file__", None):
        return SCRIPT
    return module


@contextlib.contextmanager
def _registering_from(source: str | None, target: str):
    """Worlds registered in the block come from ``source`` (None: an installed plugin); an error
    the block raises is a :class:`WorldImportError` naming ``target``."""
    _IMPORTING.append(source)
    try:
        yield
    except WorldImportError:
        raise
    except ImportError as error:
        raise WorldImportError(f"world module {target} cannot be imported: {error}") from error
    except Exception as error:
        raise WorldImportError(f"world module {target} failed while importing: "
                               f"{type(error).__name__}: {error}") from error
    finally:
        _IMPORTING.pop()


def import_world_module(target: str) -> str:
    """Import ``target``, a module's name (``my_worlds``, ``package.worlds``) or the path of a
    ``.py`` file, for the worlds its import registers; a module already imported is not imported
    again. Returns the source the registrations record (the module's name, or the file's absolute
    path), which the config's ``imports`` keeps. Raises :class:`WorldImportError` naming the
    target and the reason."""
    if not isinstance(target, str) or not target.strip():
        raise WorldImportError(f"a world module is a module's name or a .py file's path, got {target!r}")
    if target.endswith(".py") or "/" in target:
        return _import_file(Path(target).resolve(), target)
    if target in sys.modules:
        return target
    top = target.partition(".")[0]
    if importlib.util.find_spec(top) is None and (os.path.exists(f"{top}.py") or os.path.isdir(top)) \
            and "" not in sys.path:
        sys.path.append(os.getcwd())  # as ``python -m`` would find it; console scripts leave the folder out
    with _registering_from(target, target):
        importlib.import_module(target)
    return target


def _import_file(path: Path, target: str) -> str:
    """Import a ``.py`` file as the module of its stem's name (so that what it pickles unpickles in
    another process that imported it), once; returns its path."""
    if not path.is_file():
        raise WorldImportError(f"world module {target}: no such file")
    loaded = sys.modules.get(path.stem)
    if loaded is not None:
        if getattr(loaded, "__file__", None) and str(path) == str(Path(loaded.__file__).resolve()):
            return str(path)
        raise WorldImportError(f"world module {target}: a module named {path.stem!r} is imported already; "
                               f"rename the file")
    spec = importlib.util.spec_from_file_location(path.stem, path)
    if spec is None or spec.loader is None:
        raise WorldImportError(f"world module {target}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    try:
        with _registering_from(str(path), target):
            spec.loader.exec_module(module)
    except WorldImportError:
        sys.modules.pop(path.stem, None)
        raise
    return str(path)


def load_world_plugins() -> None:
    """Register the worlds of installed packages' :data:`ENTRY_POINT_GROUP` entry points, once per
    process (every function that looks a world up by name calls it). One that fails is left out,
    and asking for it by name gives its error."""
    global _PLUGINS_LOADED
    if _PLUGINS_LOADED:
        return
    _PLUGINS_LOADED = True
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        if entry.name in BUILT_IN or entry.name in _REGISTERED:
            continue
        try:
            with _registering_from(None, entry.value):
                loaded = entry.load()
                if entry.attr is not None:
                    loaded()
        except WorldImportError as error:  # a broken plugin must not take the other worlds down
            _PLUGIN_ERRORS[entry.name] = str(error)
            continue
        if entry.name not in _REGISTERED:
            _PLUGIN_ERRORS[entry.name] = f"{entry.value} was loaded but registered no world {entry.name!r}"


def world_names() -> tuple[str, ...]:
    """The worlds that can be played: the built-in ones and those registered (installed plugins
    included)."""
    load_world_plugins()
    return (*BUILT_IN, *_REGISTERED)


def world_source(name: str) -> str | None:
    """What another process imports to register the world ``name`` (a module's name, a ``.py``
    path, or :data:`SCRIPT`); None for a built-in world or an installed plugin's."""
    check_world_name(name)
    return _SOURCES.get(name)


def world_sources(names: Sequence[str]) -> list[str]:
    """What another process imports to register the worlds ``names`` (for the trainer's worker
    processes); the built-in worlds and installed plugins need nothing. A world registered in a
    script cannot be imported elsewhere: a ``ValueError`` says how to make it importable."""
    sources = []
    for name in names:
        source = world_source(name)
        if source is None:
            continue
        if source == SCRIPT:
            raise ValueError(f"world {name!r} was registered in a script (or exec'd code), which other processes "
                             f"cannot import: put it in a module (or a .py file of its own) and name that in the "
                             f"config's imports (--import MODULE)")
        if source not in sources:
            sources.append(source)
    return sources


def unknown_world_error(world: Any) -> ValueError:
    """The error for a world name that is not registered, saying how a world of one's own is seen."""
    if world in _PLUGIN_ERRORS:
        return ValueError(f"world {world!r} comes from an installed plugin that did not load: {_PLUGIN_ERRORS[world]}")
    return ValueError(f"world must be one of {', '.join(world_names())}, got {world!r}; a world of one's own is "
                      f"registered by its module (name it in the config's imports, or --import MODULE) or by an "
                      f"installed package's {ENTRY_POINT_GROUP!r} entry point (docs/world.md)")


def check_world_name(world: Any) -> None:
    """A ``ValueError`` unless ``world`` names a world that can be played (:func:`unknown_world_error`)."""
    if world not in world_names():
        raise unknown_world_error(world)


def has_heading(world: str, maze: str = "UMaze") -> bool:
    """Whether the world's body has a heading (the car's yaw), without building it or its spec's
    simulator."""
    check_world_name(world)
    if world in BUILT_IN:
        return world == "car"
    return _REGISTERED[world][1].heading is not None


def world_spec(world: str = "car", maze: str | None = "UMaze") -> WorldSpec:
    """The spec of a world by name (``maze`` for ``point_maze``; another world takes only the
    default or None, which the trainer passes through for every world)."""
    check_world_name(world)
    if world != "point_maze" and maze not in (None, "UMaze"):
        raise ValueError(f"maze is the point_maze world's; the {world} world has none (got {maze!r})")
    if world == "car":
        from amtc.envs.observations import CAR_SPEC

        return CAR_SPEC
    if world == "point_maze":
        from amtc.envs.point_maze import point_maze_spec

        return point_maze_spec(maze)
    return _REGISTERED[world][1]


def make_world(world: str = "car", *, layout: Any = "random", maze: str | None = "UMaze",
               spawn_margin: float | None = None, maps: bool = True, seed: int | None = None
               ) -> tuple[World, WorldSpec]:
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
              goal_radius: float = 1.0, maps: bool = True, raster=None) -> np.ndarray:
    """The maps of a round body (:meth:`World.occupancy`): [body, obstacles], or with ``goal`` also
    its disc, on ``raster`` (an :class:`amtc.envs.raster.Raster`; the car's by default, which
    PointMaze uses); all zeros without ``maps``. ``obstacles`` is the world's obstacle channel on
    the same raster, drawn once (:meth:`amtc.envs.raster.Raster.obstacle_map`)."""
    if raster is None:
        from amtc.envs.raster import CAR as raster

    grid = np.zeros((2 if goal is None else 3, MAP_PIXELS, MAP_PIXELS), np.uint8)
    if maps:
        raster.draw_disc(grid[0], position[0], position[1], body_radius)
        grid[1] = obstacles
        if goal is not None:
            raster.draw_disc(grid[2], float(goal[0]), float(goal[1]), goal_radius)
    return grid


def body_picture(layout, position: tuple[float, float], body_radius: float, half_extent: tuple[float, float],
                 path, goal=None, paths=None, goal_radius: float = 1.0, start=None,
                 heading: float | None = None) -> np.ndarray:
    """A round body's top-down picture (:meth:`World.render`), the world's walls and boxes in
    ``layout``, zoomed to its ``half_extent``; ``paths`` default to ``path`` in the student's colour.
    With ``heading`` (rad) the body carries a line from its centre that way."""
    from amtc.envs.rendering import STUDENT_PATH, draw_top_down

    extent = max(half_extent)
    return draw_top_down(layout, goal=goal, goal_radius=goal_radius, start=path[0] if start is None else start,
                         paths=[(path, STUDENT_PATH)] if paths is None else paths,
                         extent=extent, floor=extent, ball=(position[0], position[1], body_radius),
                         ball_heading=heading)


class PlanarWorld:
    """A base for a world of one's own: all but the physics, for a body in a rectangle of
    ``spec.half_extent`` with the boxes of ``layout`` (none by default).

    A subclass implements ``place(x, y, heading)`` (the body at rest there, ``path`` restarted),
    ``step(action)`` (starting with :meth:`check_action`, so that a bad action is refused as in
    every world), ``snapshot()`` / ``restore(snapshot)``, ``position`` and ``state()``; it
    overrides ``reachable(start, goal)`` when obstacles can cut a goal off (every free goal is
    reachable here). The rest is here: seeded resets at free points, free points and clearance,
    goal drawing, maps and pictures, ``state_dict`` from ``snapshot``.

    - Resets (:meth:`reset`): the start's position is drawn from ``rng``, then, for a body with a
      heading (``spec.heading`` not None), its heading, uniform in [-pi, pi).
    - A body with a heading keeps ``heading`` (rad) up to date, and its ``state()[spec.heading]``
      is heading / pi, in [-1, 1]: :meth:`check_heading` refuses any other value (radians, most
      likely) at every reset and, through :meth:`check_action`, before every step.
    - Maps (:meth:`occupancy`) are drawn on :attr:`raster`, the world's own extent: the square of
      the larger of ``spec.half_extent`` plus one pixel of wall band each side. The obstacle channel
      marks the walls (every pixel reaching outside ``|x| <= hx, |y| <= hy``) and the boxes.
    - Pictures (:meth:`render`) show a body with a heading with a line from its centre that way.
    """

    layout: tuple = ()
    heading = 0.0
    """The body's heading (rad); a body with one keeps it up to date (``place`` and ``step``)."""
    reset_options = ("layout", "pose")
    """``layout`` is taken and ignored (evaluation passes every world its case's), ``pose`` places the body."""
    BODY_RADIUS = 0.1
    """How large the body is drawn on the maps and pictures (m)."""

    def __init__(self, spec: WorldSpec, maps: bool = True, seed: int | None = None, spawn_margin: float | None = None):
        self.spec, self.maps = spec, maps
        self.spawn_margin = 0.3 if spawn_margin is None else float(spawn_margin)
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        self.reset()

    def check_action(self, action) -> np.ndarray:
        """``action`` checked as every world checks it (:func:`check_world_action`), then clipped
        to the spec's action box: what ``step`` applies. The state's heading entry is checked first
        (:meth:`check_heading`)."""
        checked = check_world_action(action, self.spec)
        self.check_heading()
        return np.clip(checked, self.spec.action_low, self.spec.action_high)

    def check_heading(self) -> None:
        """A ``ValueError`` when the state's heading entry is not heading / pi in [-1, 1] (nothing
        to check for a body without a heading)."""
        index = self.spec.heading
        if index is None:
            return
        value = float(self.state()[index])
        if not -1.0 - 1e-6 <= value <= 1.0 + 1e-6:
            raise ValueError(f"state()[{index}] must be heading / pi in [-1, 1], got {value:.3g}: divide the "
                             f"heading in radians by pi (wrapped to [-pi, pi] first)")

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """A seeded start at a free point, or at ``options["pose"]``; another option is refused.

        The position is drawn from ``rng`` (``reset(seed=...)`` seeds it), then, for a body with a
        heading (``spec.heading`` not None), the heading, uniform in [-pi, pi); a pose (x, y)
        fixes the position, (x, y, heading) both. A body without a heading draws nothing more and
        is placed at heading 0 (or the pose's). The state's heading entry is then checked
        (:meth:`check_heading`)."""
        pose = check_reset_options(options, self.reset_options).get("pose")
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        x, y = self.sample_free_point(self.spawn_margin) if pose is None else (float(pose[0]), float(pose[1]))
        if pose is not None and len(pose) >= 3:
            heading = float(pose[2])
        elif self.spec.heading is not None:
            heading = float(self.rng.uniform(-np.pi, np.pi))
        else:
            heading = 0.0
        self.place(x, y, heading)
        self.steps = 0
        self.check_heading()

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

    @property
    def raster(self):
        """The :class:`amtc.envs.raster.Raster` the maps are drawn on (the spec's ``map_half``)."""
        if getattr(self, "_raster", None) is None:
            self._raster = self.spec.raster()
        return self._raster

    def occupancy(self, goal=None, goal_radius: float = 1.0) -> np.ndarray:
        """uint8 [body, obstacles] (and the goal's disc) on :attr:`raster`."""
        return body_maps(self.position, self.BODY_RADIUS, self._obstacle_map(), goal, goal_radius, self.maps,
                         raster=self.raster)

    def _obstacle_map(self) -> np.ndarray:
        """The obstacle channel of ``layout``, the walls beyond ``spec.half_extent`` with it, drawn
        once per layout (maps are taken every step)."""
        if getattr(self, "_drawn", (None, None))[0] is not self.layout:
            self._drawn = (self.layout, self.raster.obstacle_map(self.layout, self.spec.half_extent))
        return self._drawn[1]

    def render(self, goal=None, paths=None, goal_radius: float = 1.0, start=None) -> np.ndarray:
        heading = None if self.spec.heading is None else float(self.heading)
        return body_picture(self.layout, self.position, self.BODY_RADIUS, self.spec.half_extent, self.path,
                            goal, paths, goal_radius, start, heading=heading)

    def state_dict(self, snapshots: Sequence[Any] = ()) -> dict:
        return {"now": self.snapshot(), "rng": self.rng.bit_generator.state, "snapshots": list(snapshots)}

    def load_state_dict(self, state: dict) -> list:
        self.restore(state["now"])
        self.rng.bit_generator.state = state["rng"]
        return list(state["snapshots"])

    def close(self) -> None:
        """Nothing to free unless the simulator holds something."""
