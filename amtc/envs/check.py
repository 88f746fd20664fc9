"""Check a world against the contracts of :class:`amtc.envs.worlds.World`, as Gymnasium's
``check_env`` checks an env: before a world of one's own is trained on, not while it runs.

The games rely on promises a world's code cannot show by itself (a restore that forgets the
velocity, a heading in radians, a start inside a box all run without an error and silently spoil
training). :func:`check_world` builds the world, runs every check below, collects every failure
and raises one :class:`WorldCheckError` listing them, one line each with what was found and the
fix; when all pass it returns a :class:`WorldReport`. A world that cannot be built fails ``build``,
and nothing else runs. The checks:

- ``spec``: the :class:`~amtc.envs.worlds.WorldSpec` is consistent (bounds, action box, extents,
  indices, time step);
- ``state``: ``state()`` is a new float32 array of the spec's size, finite and inside the spec's
  bounds after reset and after steps (observations are clipped to the bounds, so values outside
  saturate silently);
- ``heading``: ``state()[spec.heading]`` is ``world.heading / pi``, in [-1, 1] (0 without one);
- ``position``: a float pair inside ``half_extent``, ``state()[:2]``, the path's last entry;
  ``path[0]`` the start and ``steps`` counting from 0 after a reset;
- ``seeding``: ``reset(seed=s)`` twice gives the same start and the same steps, whatever NumPy's
  and Python's global generators hold; another seed another start; ``world.rng`` alone decides;
- ``reset_options``: an unknown option is refused, ``layout`` is taken, ``pose`` places the body;
- ``restore``: after ``restore(snapshot())`` the same random actions give bit-identical states and
  positions (twice), and ``steps`` and ``path`` come back;
- ``state_dict``: it pickles, and a fresh world loaded from it (and from its snapshot) goes on
  bit-identically, with the same ``rng``;
- ``actions``: an action outside the box is clipped to it; NaN, inf, another shape, a string, a
  bool or complex array and None raise ``ValueError`` and change nothing;
- ``starts``: many seeded starts are at rest, ``spawn_margin`` clear and inside the walls;
- ``free_points``: ``sample_free_point(margin)`` is ``margin`` clear; ``clearance`` is at most 0
  inside a box of ``layout`` and outside the world;
- ``place``: ``place(x, y, heading)`` puts the body there at rest, path restarted;
- ``goals``: ``draw_goal`` finds free goals in a distance band, from the generator it is given;
- ``maps``: ``occupancy()`` uint8 0/1 (2, 75, 75), with a goal (3, 75, 75), body and goal drawn
  (a world built with ``maps=False`` may give zeros);
- ``render``: ``render(goal=...)`` is uint8 (H, W, 3);
- ``touching``: ``touching()`` is a bool;
- ``close``: ``close()`` twice is safe.

From the command line (exit 0 when all pass, 1 when a check fails, 2 on a user error)::

    python -m amtc.envs.check car
    python -m amtc.envs.check floor --import my_worlds.py --seed 3

prints a line per check, and for a world whose snapshot forgets the velocity, for example::

    ok    spec: 4 state entries, 2 action entries, half_extent (3.0, 3.0)
    ...
    FAIL  restore: after restore(snapshot()) the state (entries [2, 3], max difference 0.304) differs
          from the snapshot's: snapshot must capture the whole physical state (velocities too)

From Python, for a registered name or for a factory and its spec::

    from amtc.envs.check import check_world
    report = check_world(Floor, spec=SPEC)   # raises WorldCheckError naming each failed check
    print(report.passed)

A check uses random actions from a generator of its own (``seed``), ``steps``-step rollouts and
``resets`` seeded starts; the car and the maze take about 0.3 s each.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import pickle
import random
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from amtc.envs import worlds
from amtc.envs.worlds import MAP_PIXELS, MissingExtraError, WorldSpec

CHECKS = ("spec", "state", "heading", "position", "seeding", "reset_options", "restore", "state_dict", "actions",
          "starts", "free_points", "place", "goals", "maps", "render", "touching", "close")
"""The checks, in the order they run."""

CLOSE = 1e-5
"""Tolerance of what is read back after being set (positions, headings, a body at rest), in m, rad, m/s."""
MARGIN_TOLERANCE = 1e-4
"""How far a start or a free point may fall short of its margin (m): rounding, not a wrong draw."""


class WorldCheckError(ValueError):
    """One or more checks failed; ``failures`` holds (check, message) pairs, ``passed`` the rest."""

    def __init__(self, world: str, failures: list[tuple[str, str]], passed: tuple[str, ...],
                 details: dict[str, str] | None = None):
        self.world, self.failures, self.passed, self.details = world, tuple(failures), passed, dict(details or {})
        lines = [f"{name}: {message}" for name, message in failures]
        super().__init__(f"the {world} world failed {_checks(len(failures))} ({len(passed)} passed):\n"
                         + "\n".join(lines))


def _checks(count: int) -> str:
    return f"{count} check" if count == 1 else f"{count} checks"


@dataclass(frozen=True)
class WorldReport:
    """What :func:`check_world` found when every check passed: ``passed`` the check names,
    ``details`` what each verified, ``seconds`` how long it took."""

    world: str
    passed: tuple[str, ...]
    details: dict[str, str]
    seconds: float


class _Failed(Exception):
    """A check's failure: what was found and the fix, as one line."""


def _expect(ok: bool, message: str) -> None:
    if not ok:
        raise _Failed(message)


def check_world(world: str | Callable[..., Any], *, spec: WorldSpec | None = None, seed: int = 0, steps: int = 30,
                resets: int = 50, maps: bool = True) -> WorldReport:
    """Check a world by its registered name (built as ``make_world(name, seed=..., maps=...)``) or a
    factory called as the registry calls it (``make(maps=..., seed=..., spawn_margin=None)``) with
    its ``spec``; raise :class:`WorldCheckError` listing every failed check, or return the report.

    A name that is not registered is a ``ValueError``, a missing simulator a ``MissingExtraError``:
    not the world's failures."""
    if isinstance(world, str):
        worlds.check_world_name(world)
        name, spec = world, (worlds.world_spec(world) if spec is None else spec)

        def build(world_seed: int):
            return worlds.make_world(name, seed=world_seed, maps=maps)[0]
    else:
        if not callable(world):
            raise ValueError(f"check_world takes a world's name or its factory, got {type(world).__name__}")
        if not isinstance(spec, WorldSpec):
            raise ValueError("check_world(factory) needs spec=, the WorldSpec the world is registered with")
        name = spec.name or getattr(world, "__name__", "world")

        def build(world_seed: int):
            return world(maps=maps, seed=world_seed, spawn_margin=None)

    began = time.perf_counter()
    low, high = np.asarray(spec.action_low, np.float64), np.asarray(spec.action_high, np.float64)
    if not (low.ndim == 1 and low.shape == high.shape and low.size and np.all(np.isfinite(low))
            and np.all(np.isfinite(high)) and np.all(low < high)):
        raise WorldCheckError(name, [("spec", f"the action box {low.tolist()} to {high.tolist()} is not a finite box "
                                              f"with low < high, which every other check draws actions from: fix the "
                                              f"WorldSpec's action_low and action_high")], ())
    try:
        built = build(seed)
    except MissingExtraError:
        raise
    except Exception as error:  # a world that cannot be built is the first failure
        raise WorldCheckError(name, [("build", f"building the world {_raised(error)}: fix its constructor")],
                              ()) from error
    checker = _Checker(built, spec, build, seed, steps, resets, maps)
    failures, details = [], {}
    try:
        for check in CHECKS:
            try:
                details[check] = getattr(checker, f"check_{check}")()
            except _Failed as failure:
                failures.append((check, str(failure)))
            except Exception as error:  # noqa: BLE001 - a world's error is a failure of the check it broke
                failures.append((check, _broken(error)))
    finally:
        with contextlib.suppress(Exception):
            built.close()
    passed = tuple(check for check in CHECKS if check in details)
    if failures:
        raise WorldCheckError(name, failures, passed, details)
    return WorldReport(name, passed, details, time.perf_counter() - began)


def _point(point) -> str:
    """(x, y) to 4 digits, for messages."""
    try:
        return f"({float(point[0]):.4g}, {float(point[1]):.4g})"
    except (TypeError, ValueError, IndexError):
        return repr(point)


def _broken(error: Exception) -> str:
    """A check stopped by an error: the world's own, or the checker's on what the world gave it."""
    frames = traceback.extract_tb(error.__traceback__)
    if frames and frames[-1].filename == __file__:
        return f"the check could not run on what the world gave it ({_raised(error)}): see the other failures"
    return f"the world {_raised(error)}: fix it and run again"


def _raised(error: BaseException) -> str:
    """``raised KeyError: 'x' (floor.py:32, in restore)``: the error and the line it came from."""
    frames = traceback.extract_tb(error.__traceback__)
    where = f" ({frames[-1].filename.rsplit('/', 1)[-1]}:{frames[-1].lineno}, in {frames[-1].name})" if frames else ""
    return f"raised {type(error).__name__}: {error}{where}"


@contextlib.contextmanager
def _global_generators(seed: int):
    """NumPy's and Python's global generators seeded with ``seed`` for the block, then put back: a
    world that draws from them gives different starts under different seeds here."""
    numpy_state, python_state = np.random.get_state(), random.getstate()
    np.random.seed(seed)
    random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(numpy_state)
        random.setstate(python_state)


def _difference(state_a: np.ndarray, position_a, state_b: np.ndarray, position_b) -> str | None:
    """How two (state, position) pairs differ ("state entries [2, 3], max difference 0.304"); None
    when they are bit-identical."""
    if state_a.shape != state_b.shape:
        return f"state shape ({state_a.shape} and {state_b.shape})"
    if not np.array_equal(state_a, state_b, equal_nan=True):
        gap = np.abs(state_a.astype(np.float64) - state_b)
        entries = np.flatnonzero(~((state_a == state_b) | (np.isnan(state_a) & np.isnan(state_b))))
        return f"state (entries {entries.tolist()}, max difference {float(np.nanmax(gap, initial=0.0)):.3g})"
    if position_a != position_b:
        return f"position ({position_a} and {position_b})"
    return None


def _first_difference(first: list, second: list) -> str | None:
    """Where two rollouts of (state, position) first differ ("state at step 4 (entries [2],
    max difference 0.001)"); None when they are bit-identical."""
    for step, ((state_a, position_a), (state_b, position_b)) in enumerate(zip(first, second), start=1):
        difference = _difference(state_a, position_a, state_b, position_b)
        if difference is not None:
            what, _, detail = difference.partition(" ")
            return f"{what} at step {step} {detail}"
    return None


class _Checker:
    """The checks, one method each: a ``str`` of what it verified, or a :class:`_Failed`."""

    def __init__(self, world, spec: WorldSpec, build: Callable[[int], Any], seed: int, steps: int, resets: int,
                 maps: bool):
        self.world, self.spec, self.build, self.seed, self.maps = world, spec, build, seed, maps
        self.steps, self.resets = steps, resets
        self.low = np.asarray(spec.action_low, np.float64)
        self.high = np.asarray(spec.action_high, np.float64)
        generator = np.random.default_rng(seed)
        self.actions = generator.uniform(self.low, self.high, (steps, len(self.low))).astype(np.float32)
        self.warmup = generator.uniform(self.low, self.high, (5, len(self.low))).astype(np.float32)
        self.restore_works = False

    # Helpers ---------------------------------------------------------------------------------

    def rollout(self, world, actions) -> list[tuple[np.ndarray, tuple]]:
        """(state, position) after each action."""
        out = []
        for action in actions:
            world.step(action)
            out.append((np.array(world.state(), copy=True), world.position))
        return out

    def start(self, world) -> tuple[np.ndarray, tuple]:
        return np.array(world.state(), copy=True), world.position

    def warmed_up(self, world=None):
        """The world reset with the check's seed and a few steps on, so it moves."""
        world = self.world if world is None else world
        world.reset(seed=self.seed)
        self.rollout(world, self.warmup)
        return world

    def entries(self, indices) -> np.ndarray:
        """The state's entries at the spec's ``indices``; a failure, not an IndexError, when the state
        is too short for them (the ``state`` check says more)."""
        state = np.asarray(self.world.state(), np.float64).reshape(-1)
        _expect(all(0 <= i < state.size for i in indices),
                f"state() has {state.size} entries, too few for the spec's indices {tuple(indices)}: return the spec's "
                f"{self.spec.state_dim} entries")
        return state[list(indices)]

    def velocity(self) -> np.ndarray:
        return self.entries(self.spec.velocity)

    def free_point(self) -> tuple[float, float]:
        x, y = self.world.sample_free_point(self.world.spawn_margin)
        return float(x), float(y)

    # Checks ----------------------------------------------------------------------------------

    def check_spec(self) -> str:
        spec, problems = self.spec, []
        low, high = np.asarray(spec.state_low), np.asarray(spec.state_high)
        if low.ndim != 1 or low.shape != high.shape:
            problems.append(f"state_low {low.shape} and state_high {high.shape} must be 1-D of one shape")
        elif np.any(np.isnan(low)) or np.any(np.isnan(high)) or np.any(low > high):
            problems.append(f"state_low must be <= state_high entry by entry, got {low.tolist()} and {high.tolist()}")
        size = len(low) if low.ndim == 1 else 0
        if size < 2:
            problems.append(f"the state needs at least x and y (entries 0 and 1), has {size}")
        a_low, a_high = np.asarray(spec.action_low, np.float64), np.asarray(spec.action_high, np.float64)
        if a_low.ndim != 1 or a_low.shape != a_high.shape or a_low.size == 0:
            problems.append(f"action_low {a_low.shape} and action_high {a_high.shape} must be 1-D of one shape")
        elif not (np.all(np.isfinite(a_low)) and np.all(np.isfinite(a_high)) and np.all(a_low < a_high)):
            problems.append(f"the action box must be finite with low < high, got {a_low.tolist()} to {a_high.tolist()}")
        half, bound = tuple(spec.half_extent), tuple(spec.observation_bound)
        if len(half) != 2 or not all(math.isfinite(h) and h > 0 for h in half):
            problems.append(f"half_extent must be two finite sizes > 0 (m), got {half}")
        elif len(bound) != 2 or not all(b >= h for b, h in zip(bound, half)):
            problems.append(f"observation_bound {bound} must be >= half_extent {half}: goals lie inside the world")
        indices = {"velocity": tuple(spec.velocity), "pose_free": tuple(spec.pose_free)}
        if spec.heading is not None:
            indices["heading"] = (spec.heading,)
        for field, values in indices.items():
            if not all(isinstance(i, (int, np.integer)) and 0 <= i < size for i in values):
                problems.append(f"{field} {values} must be indices into the state's {size} entries")
        if len(indices["velocity"]) != 2 or len(set(indices["velocity"])) != 2:
            problems.append(f"velocity must be the two indices of (vx, vy), got {indices['velocity']}")
        pose = {0, 1} | ({spec.heading} if spec.heading is not None else set())
        if set(indices["pose_free"]) & pose or set(indices["velocity"]) & pose:
            problems.append(f"pose_free {spec.pose_free} and velocity {spec.velocity} must not hold x, y (0, 1) "
                            f"or the heading ({spec.heading})")
        if not (isinstance(spec.time_step, (int, float)) and math.isfinite(spec.time_step) and spec.time_step > 0):
            problems.append(f"time_step must be a step's seconds > 0, got {spec.time_step!r}")
        _expect(not problems, "; ".join(problems) + ": fix the WorldSpec")
        return f"{size} state entries, {len(a_low)} action entries, half_extent {half}"

    def _state_ok(self, state, when: str) -> None:
        spec = self.spec
        _expect(isinstance(state, np.ndarray), f"state() {when} is a {type(state).__name__}: return a numpy array")
        _expect(state.dtype == np.float32, f"state() {when} is {state.dtype}: return float32 (np.array(..., "
                                           f"dtype=np.float32)), as the observation spaces are")
        _expect(state.shape == (spec.state_dim,), f"state() {when} has shape {state.shape}, the spec "
                                                  f"({spec.state_dim},): return the spec's entries, in order")
        bad = np.flatnonzero(~np.isfinite(state))
        if bad.size:
            raise _Failed(f"state()[{int(bad[0])}] {when} is {state[bad[0]]}: the state must be finite")
        outside = np.flatnonzero((state < spec.state_low) | (state > spec.state_high))
        if outside.size:
            i = int(outside[0])
            raise _Failed(f"state()[{i}] = {state[i]:.4g} {when} is outside the spec's [{spec.state_low[i]:.4g}, "
                          f"{spec.state_high[i]:.4g}]: observations are clipped to the bounds, so it saturates "
                          f"silently; widen state_low/state_high or keep the state inside")

    def check_state(self) -> str:
        world = self.world
        world.reset(seed=self.seed)
        self._state_ok(world.state(), "after reset")
        for step, action in enumerate(self.actions, start=1):
            world.step(action)
            self._state_ok(world.state(), f"after step {step}")
        held = world.state()
        kept = held.copy()
        _expect(np.array_equal(world.state(), kept), "two calls of state() without a step differ: state() must "
                                                     "only read the world")
        world.step(self.actions[0])
        _expect(np.array_equal(held, kept), "a step changed the array an earlier state() returned: return a new "
                                            "array each call (observations are kept)")
        return f"float32 ({self.spec.state_dim},), finite, inside the bounds after reset and {self.steps} steps"

    def _heading_ok(self, when: str) -> None:
        world, spec = self.world, self.spec
        heading = world.heading
        _expect(isinstance(heading, (int, float, np.floating, np.integer)) and math.isfinite(heading),
                f"world.heading {when} is {heading!r}: it must be a finite float (rad)")
        if spec.heading is None:
            _expect(heading == 0, f"world.heading {when} is {heading:.4g} but the spec has no heading: it must be 0 "
                                  f"for a body without one (or set the spec's heading index)")
            return
        value = float(self.entries((spec.heading,))[0])
        if abs(value - heading / math.pi) <= CLOSE:
            _expect(-1 <= value <= 1, f"state()[{spec.heading}] {when} is {value:.4g}, outside [-1, 1]: keep "
                                      f"world.heading in [-pi, pi]")
            return
        radians = abs(value - heading) <= CLOSE
        raise _Failed(f"state()[{spec.heading}] {when} is {value:.4g} where world.heading / pi is "
                      f"{heading / math.pi:.4g}{' (it holds radians)' if radians else ''}: store heading / pi there, "
                      f"in [-1, 1]; the body-frame features (network.car_frame) read it so, and another value "
                      f"silently gives them wrong")

    def check_heading(self) -> str:
        world = self.world
        world.reset(seed=self.seed)
        self._heading_ok("after reset")
        for step, action in enumerate(self.actions, start=1):
            world.step(action)
            self._heading_ok(f"after step {step}")
        x, y = self.free_point()
        world.place(x, y, 2.0)
        self._heading_ok("after place(x, y, 2.0)")
        if self.spec.heading is None:
            return "no heading: world.heading is 0"
        return f"state()[{self.spec.heading}] is world.heading / pi, in [-1, 1]"

    def _position_ok(self, when: str) -> tuple[float, float]:
        world, (half_x, half_y) = self.world, self.spec.half_extent
        position = world.position
        pair = (isinstance(position, tuple) and len(position) == 2
                and all(isinstance(v, (float, int, np.floating, np.integer)) and not isinstance(v, bool)
                        for v in position))
        _expect(pair, f"position {when} is {position!r}: it must be a tuple (x, y) of two floats")
        x, y = float(position[0]), float(position[1])
        _expect(math.isfinite(x) and math.isfinite(y), f"position {when} is {_point(position)}: it must be finite")
        _expect(abs(x) <= half_x + CLOSE and abs(y) <= half_y + CLOSE,
                f"position {when} is ({x:.4g}, {y:.4g}), outside half_extent {self.spec.half_extent}: keep the body "
                f"inside the world, or widen half_extent")
        state = np.asarray(world.state(), np.float64)
        _expect(state.size >= 2 and abs(state[0] - x) <= 1e-4 and abs(state[1] - y) <= 1e-4,
                f"state()[:2] {when} is {state[:2].tolist()}, the position ({x:.6g}, {y:.6g}): the state must start "
                f"with x, y (hindsight goals and the goal features read them there)")
        last = world.path[-1] if world.path else None
        _expect(last is not None and abs(last[0] - x) <= CLOSE and abs(last[1] - y) <= CLOSE,
                f"path[-1] {when} is {_point(last)}, the position ({x:.6g}, {y:.6g}): append the position to path "
                f"after each step")
        return x, y

    def check_position(self) -> str:
        world = self.world
        world.reset(seed=self.seed)
        start = self._position_ok("after reset")
        _expect(world.steps == 0, f"steps after reset is {world.steps}: reset must set it to 0")
        _expect(len(world.path) == 1, f"path after reset has {len(world.path)} entries: reset must restart it "
                                      f"at the start")
        for step, action in enumerate(self.actions, start=1):
            world.step(action)
            self._position_ok(f"after step {step}")
            _expect(world.steps == step, f"steps after {step} steps is {world.steps}: count each step")
            _expect(len(world.path) == step + 1, f"path after {step} steps has {len(world.path)} entries, not "
                                                 f"{step + 1}: the start, then one per step")
        first = world.path[0]
        _expect(abs(first[0] - start[0]) <= CLOSE and abs(first[1] - start[1]) <= CLOSE,
                f"path[0] after {self.steps} steps is {_point(first)}, the start was {_point(start)}: the path's "
                f"first entry is the start")
        return f"a float pair inside half_extent, state()[:2] and path[-1]; steps and path counted over {self.steps}"

    def check_seeding(self) -> str:
        world, seed = self.world, self.seed
        _expect(isinstance(world.rng, np.random.Generator),
                f"world.rng is a {type(world.rng).__name__}: it must be the world's numpy Generator")
        fix = ("draw every start from world.rng, which reset(seed=...) seeds (not np.random, random or a fresh "
               "default_rng())")
        with _global_generators(1):
            world.reset(seed=seed)
            first = self.start(world)
            first_steps = self.rollout(world, self.actions)
        with _global_generators(2):
            world.reset(seed=seed)
            second = self.start(world)
            second_steps = self.rollout(world, self.actions)
        _expect(np.array_equal(first[0], second[0]) and first[1] == second[1],
                f"reset(seed={seed}) twice gave two starts, at {_point(first[1])} and {_point(second[1])}: {fix}")
        difference = _first_difference(first_steps, second_steps)
        _expect(difference is None, f"reset(seed={seed}) and the same actions gave another {difference}: step must "
                                    f"draw no randomness from anywhere but world.rng")
        world.reset(seed=seed + 1)
        other = self.start(world)
        _expect(not np.array_equal(first[0], other[0]),
                f"reset(seed={seed}) and reset(seed={seed + 1}) gave the same start {_point(first[1])}: seed "
                f"world.rng with the seed reset is given")
        world.reset(seed=seed)
        saved = world.rng.bit_generator.state
        world.reset()
        after = self.start(world)
        world.rng.bit_generator.state = saved
        world.reset()
        again = self.start(world)
        _expect(np.array_equal(after[0], again[0]) and after[1] == again[1],
                f"reset() from the same world.rng state gave two starts, {_point(after[1])} and "
                f"{_point(again[1])}: {fix}")
        return f"reset(seed={seed}) repeats its start and steps; another seed starts elsewhere; world.rng decides"

    def check_reset_options(self) -> str:
        world = self.world
        known = getattr(world, "reset_options", None)
        _expect(known is None or (isinstance(known, (tuple, list)) and all(isinstance(k, str) for k in known)),
                f"reset_options is {known!r}: it must be a tuple of the option names reset takes")
        try:
            world.reset(seed=self.seed, options={"no_such_option": 1})
        except ValueError:
            pass
        else:
            raise _Failed("reset(options={'no_such_option': 1}) was taken: refuse an unknown option with a "
                          "ValueError that names the known ones (amtc.envs.worlds.check_reset_options)")
        known = tuple(known or ())
        done = ["an unknown option refused"]
        if "layout" in known:
            world.reset(seed=self.seed)
            world.reset(seed=self.seed, options={"layout": world.layout})
            done.append("layout taken")
        if "pose" in known:
            world.reset(seed=self.seed)
            x, y = self.free_point()
            world.reset(seed=self.seed, options={"pose": (x, y, 0.5)})
            position = world.position
            _expect(abs(position[0] - x) <= CLOSE and abs(position[1] - y) <= CLOSE,
                    f"reset(options={{'pose': ({x:.4g}, {y:.4g}, 0.5)}}) put the body at {_point(position)}: the "
                    f"pose fixes the start")
            _expect(world.steps == 0 and len(world.path) == 1,
                    f"after reset with a pose steps is {world.steps} and path has {len(world.path)} entries: 0 and 1")
            done.append("pose places the body")
        return ", ".join(done)

    def check_restore(self) -> str:
        world = self.warmed_up()
        snapshot = world.snapshot()
        at_snapshot = (np.array(world.state(), copy=True), world.position, world.steps, list(world.path))
        first = self.rollout(world, self.actions)
        n = len(self.actions)
        for attempt in ("", " a second time"):
            world.restore(snapshot)
            state, position, steps, path = at_snapshot
            difference = _difference(np.asarray(world.state()), world.position, state, position)
            _expect(difference is None, f"after restore(snapshot()){attempt} the {difference} differs from the "
                                        f"snapshot's: snapshot must capture the whole physical state (velocities too)")
            _expect(world.steps == steps, f"restore{attempt} left steps at {world.steps}, the snapshot's is {steps}: "
                                          f"the snapshot must hold steps")
            _expect(list(world.path) == path, f"restore{attempt} left a path of {len(world.path)} entries, the "
                                              f"snapshot's has {len(path)}: the snapshot must hold a copy of the path")
            difference = _first_difference(first, self.rollout(world, self.actions))
            _expect(difference is None, f"the same {n} actions after restore(snapshot()){attempt} gave another "
                                        f"{difference}: snapshot must capture the whole physical state (velocities, "
                                        f"controller and integrator state, and any randomness step draws)")
        self.restore_works = True
        return f"{n} actions after restore(snapshot()) replay bit-identically, twice; steps and path restored"

    def check_state_dict(self) -> str:
        world = self.warmed_up()
        snapshot = world.snapshot()
        saved_rng = world.rng.bit_generator.state
        try:
            blob = pickle.dumps(world.state_dict([snapshot]))
        except (pickle.PicklingError, TypeError, AttributeError) as error:
            raise _Failed(f"state_dict() does not pickle ({type(error).__name__}: {error}): checkpoints save it "
                          f"with torch.save; hold plain data (arrays, bytes, numbers)") from error
        at_save = (world.steps, list(world.path))
        first = self.rollout(world, self.actions)
        other = self.build(self.seed + 1)
        try:
            snapshots = other.load_state_dict(pickle.loads(blob))
            fix = "state_dict must hold the whole physical state, and load_state_dict put it all back"
            _expect(other.steps == at_save[0] and list(other.path) == at_save[1],
                    f"a fresh world loaded from state_dict() has steps {other.steps} and {len(other.path)} path "
                    f"entries, the saved world {at_save[0]} and {len(at_save[1])}: save and load steps and path")
            _expect(other.rng.bit_generator.state == saved_rng,
                    "a fresh world loaded from state_dict() has another rng state: save world.rng.bit_generator.state "
                    "and load it (the next reset must be the same)")
            difference = _first_difference(first, self.rollout(other, self.actions))
            _expect(difference is None, f"a fresh world loaded from state_dict() gave another {difference} of the "
                                        f"same actions: {fix}")
            _expect(isinstance(snapshots, list) and len(snapshots) == 1,
                    f"load_state_dict() of a state_dict([snapshot]) returned {snapshots!r}: return the saved "
                    f"snapshots as a list, for the world that loaded them")
            other.restore(snapshots[0])
            difference = _first_difference(first, self.rollout(other, self.actions))
            _expect(difference is None, f"the snapshot load_state_dict() returned gave another {difference} of the "
                                        f"same actions: {fix}")
        finally:
            with contextlib.suppress(Exception):
                other.close()
        return (f"pickles; a fresh world loaded from it, and from its snapshot, goes on bit-identically for "
                f"{self.steps} steps")

    def check_actions(self) -> str:
        world, size = self.warmed_up(), len(self.low)
        width = self.high - self.low
        for outside in (self.high + 10 * width, self.low - 10 * width):
            before = world.snapshot() if self.restore_works else None
            world.step(outside.astype(np.float32))
            state = np.array(world.state(), copy=True)
            _expect(bool(np.all(np.isfinite(state))), f"step({outside.tolist()}) (outside the box) gave the state "
                                                      f"{state.tolist()}: clip an action to the spec's box")
            if before is not None:
                world.restore(before)
                world.step(np.clip(outside, self.low, self.high).astype(np.float32))
                _expect(np.array_equal(world.state(), state),
                        f"step({outside.tolist()}) gave another state than the same action clipped to the box: clip "
                        f"an action to the spec's action box (PlanarWorld.check_action does)")
        bad = {"NaN": np.full(size, np.nan), "inf": np.full(size, np.inf), "-inf": np.full(size, -np.inf),
               f"shape ({size + 1},)": np.zeros(size + 1), "a scalar": 0.5, f"shape (1, {size})": np.zeros((1, size)),
               "a string": "fast", "strings": ["0.5"] * size, "a bool array": np.ones(size, bool),
               "a complex array": np.ones(size, complex), "None": None}
        for what, action in bad.items():
            before = (np.array(world.state(), copy=True), world.position, world.steps, list(world.path))
            try:
                world.step(action)
            except ValueError:
                pass
            except Exception as error:  # any other error is the finding
                raise _Failed(f"step({what}) {_raised(error)}, not ValueError: check the action first with "
                              f"amtc.envs.worlds.check_world_action (PlanarWorld.check_action)") from error
            else:
                raise _Failed(f"step({what}) was accepted: refuse it with a ValueError before anything changes "
                              f"(amtc.envs.worlds.check_world_action; PlanarWorld.check_action)")
            after = (world.state(), world.position, world.steps, list(world.path))
            _expect(np.array_equal(before[0], after[0], equal_nan=True) and before[1:] == after[1:],
                    f"step({what}) raised ValueError but changed the world: check the action before anything "
                    f"changes")
        clipped = "clipped to the box" if self.restore_works else "taken (clipping unchecked: restore failed)"
        return f"outside the box {clipped}; {', '.join(bad)} refused with ValueError, changing nothing"

    def check_starts(self) -> str:
        world, (half_x, half_y) = self.world, self.spec.half_extent
        margin = float(world.spawn_margin)
        _expect(math.isfinite(margin) and margin >= 0, f"spawn_margin is {margin}: a clearance >= 0 (m)")
        worst = math.inf
        for seed in range(self.seed, self.seed + self.resets):
            world.reset(seed=seed)
            x, y = world.position
            clearance = float(world.clearance(x, y))
            worst = min(worst, clearance)
            _expect(abs(x) <= half_x and abs(y) <= half_y,
                    f"reset(seed={seed}) started at ({x:.4g}, {y:.4g}), outside half_extent {self.spec.half_extent}: "
                    f"start inside the walls")
            _expect(clearance >= margin - MARGIN_TOLERANCE,
                    f"reset(seed={seed}) started at ({x:.4g}, {y:.4g}), {clearance:.3g} m from an obstacle, under "
                    f"spawn_margin {margin} m: start at sample_free_point(spawn_margin), not inside or beside a box")
            speed = float(np.max(np.abs(self.velocity())))
            _expect(speed <= CLOSE, f"reset(seed={seed}) started moving (velocity entries {self.spec.velocity} up to "
                                    f"{speed:.3g}): start at rest")
            _expect(world.steps == 0 and len(world.path) == 1,
                    f"after reset(seed={seed}) steps is {world.steps} and path has {len(world.path)} entries: 0 and 1")
        return f"{self.resets} seeded starts at rest, at least spawn_margin {margin} m clear (least {worst:.3g} m)"

    def check_free_points(self) -> str:
        world, (half_x, half_y) = self.warmed_up(), self.spec.half_extent
        margin = float(world.spawn_margin)
        for _ in range(20):
            point = world.sample_free_point(margin)
            _expect(len(point) == 2 and all(math.isfinite(float(v)) for v in point),
                    f"sample_free_point({margin}) gave {point!r}: a finite (x, y)")
            x, y = float(point[0]), float(point[1])
            clearance = float(world.clearance(x, y))
            _expect(clearance >= margin - MARGIN_TOLERANCE and abs(x) <= half_x and abs(y) <= half_y,
                    f"sample_free_point({margin}) gave ({x:.4g}, {y:.4g}), {clearance:.3g} m clear: a free point keeps "
                    f"margin from every obstacle and wall")
        for box in tuple(world.layout)[:20]:
            inside = float(world.clearance(float(box.x), float(box.y)))
            _expect(inside <= 0, f"clearance at the centre of {box} is {inside:.3g}: it must be at most 0 inside an "
                                 f"obstacle of layout")
        outside = float(world.clearance(2 * half_x + 1, 2 * half_y + 1))
        _expect(outside <= 0, f"clearance outside the world, at ({2 * half_x + 1:.3g}, {2 * half_y + 1:.3g}), is "
                              f"{outside:.3g}: it must be at most 0 there")
        return f"sample_free_point({margin}) keeps its margin; clearance <= 0 in the boxes and outside"

    def check_place(self) -> str:
        world = self.warmed_up()
        x, y = self.free_point()
        world.place(x, y, -1.0)
        position = world.position
        _expect(abs(position[0] - x) <= CLOSE and abs(position[1] - y) <= CLOSE,
                f"place({x:.4g}, {y:.4g}, -1.0) put the body at {_point(position)}: put it at (x, y)")
        speed = float(np.max(np.abs(self.velocity())))
        _expect(speed <= CLOSE, f"after place the velocity entries {self.spec.velocity} are up to {speed:.3g}: place "
                                f"puts the body at rest")
        if self.spec.heading is not None:
            error = abs(math.remainder(float(world.heading) + 1.0, 2 * math.pi))
            _expect(error <= CLOSE, f"place(x, y, -1.0) left world.heading at {world.heading:.4g}: set the heading")
        _expect(len(world.path) == 1, f"after place the path has {len(world.path)} entries: place restarts it at "
                                      f"(x, y)")
        return "the body at (x, y), at rest" + (", heading as given" if self.spec.heading is not None else "")

    def check_goals(self) -> str:
        world, (half_x, half_y) = self.world, self.spec.half_extent
        world.reset(seed=self.seed)
        start, state = world.position, np.array(world.state(), copy=True)
        margin = float(world.spawn_margin)
        low, high = 0.25 * min(half_x, half_y), 0.75 * min(half_x, half_y)
        world_rng = world.rng.bit_generator.state

        def draw(tries: int) -> tuple[list, int]:
            rng, goals = np.random.default_rng(self.seed), []
            for attempt in range(1, tries + 1):
                goal = world.draw_goal(rng, start, margin, low, high)
                if goal is not None:
                    goals.append(goal)
                    if len(goals) == 3:
                        return goals, attempt
            return goals, tries

        goals, tries = draw(200)
        _expect(bool(goals), f"draw_goal(rng, {_point(start)}, {margin}, {low:.3g}, {high:.3g}) found no goal in 200 "
                             f"tries: draw a free point from rng and keep it when it lies low to high m from the start")
        for goal in goals:
            gx, gy = float(goal[0]), float(goal[1])
            distance = math.hypot(gx - start[0], gy - start[1])
            clearance = float(world.clearance(gx, gy))
            _expect(low - 1e-9 <= distance <= high + 1e-9,
                    f"draw_goal(..., low={low:.3g}, high={high:.3g}) gave ({gx:.4g}, {gy:.4g}), {distance:.3g} m from "
                    f"the start: keep only goals low to high m away")
            _expect(clearance >= margin - MARGIN_TOLERANCE and abs(gx) <= half_x and abs(gy) <= half_y,
                    f"draw_goal(..., margin={margin}) gave ({gx:.4g}, {gy:.4g}), {clearance:.3g} m clear: a goal "
                    f"keeps margin from every obstacle and wall")
        _expect(world.rng.bit_generator.state == world_rng, "draw_goal drew from world.rng: draw from the rng it is "
                                                            "given (held-out goals are drawn from their own)")
        _expect(np.array_equal(world.state(), state), "draw_goal moved the body: it must only draw")
        again, _ = draw(tries)
        _expect(again == goals, "draw_goal with an rng seeded alike gave other goals: draw only from the rng it is "
                                "given")
        return f"{len(goals)} free goals {low:.3g} to {high:.3g} m from the start in {tries} tries, from the given rng"

    def check_maps(self) -> str:
        world = self.warmed_up()
        goal = self.free_point()
        maps = {"occupancy()": (world.occupancy(), 2), "occupancy(goal)": (world.occupancy(goal), 3),
                "occupancy(goal, goal_radius=0.5)": (world.occupancy(goal, goal_radius=0.5), 3)}
        for call, (grid, channels) in maps.items():
            shape = (channels, MAP_PIXELS, MAP_PIXELS)
            _expect(isinstance(grid, np.ndarray) and grid.dtype == np.uint8 and grid.shape == shape,
                    f"{call} is {getattr(grid, 'dtype', type(grid).__name__)} {getattr(grid, 'shape', '')}: it must "
                    f"be uint8 {shape}")
            _expect(int(grid.max(initial=0)) <= 1, f"{call} holds {sorted(set(np.unique(grid).tolist()))}: maps are "
                                                   f"0/1")
        plain, with_goal = maps["occupancy()"][0], maps["occupancy(goal)"][0]
        _expect(np.array_equal(with_goal[:2], plain), "occupancy(goal)[:2] differs from occupancy(): the goal adds "
                                                      "a third channel and changes nothing else")
        if not self.maps:
            return "uint8 0/1 (2, 75, 75) and (3, 75, 75) with a goal (built with maps=False)"
        _expect(bool(plain[0].any()), "occupancy()[0], the body, is empty: draw the body (amtc.envs.worlds.body_maps), "
                                      "or check the world with maps=False if it draws no maps")
        _expect(bool(with_goal[2].any()), f"occupancy({goal})[2], the goal, is empty: draw the goal's disc")
        return "uint8 0/1 (2, 75, 75) and (3, 75, 75) with a goal; body and goal drawn"

    def check_render(self) -> str:
        world = self.warmed_up()
        goal = self.free_point()
        for call, picture in (("render(goal=...)", world.render(goal=goal)), ("render()", world.render())):
            _expect(isinstance(picture, np.ndarray) and picture.dtype == np.uint8 and picture.ndim == 3
                    and picture.shape[2] == 3 and picture.shape[0] > 0 and picture.shape[1] > 0,
                    f"{call} is {getattr(picture, 'dtype', type(picture).__name__)} {getattr(picture, 'shape', '')}:"
                    f" it must be an RGB picture, uint8 (H, W, 3)")
        return f"uint8 {picture.shape}"

    def check_touching(self) -> str:
        world = self.world
        world.reset(seed=self.seed)
        for when in ("after reset", "after a step"):
            value = world.touching()
            _expect(isinstance(value, (bool, np.bool_)), f"touching() {when} is {value!r}: it must be a bool")
            world.step(self.actions[0])
        return "a bool"

    def check_close(self) -> str:
        self.world.close()
        self.world.close()
        return "close() twice is safe"


def main(argv: list[str] | None = None) -> int:
    """``python -m amtc.envs.check NAME``: 0 when every check passes, 1 when one fails, 2 on a user
    error (an unknown world, a module that cannot be imported, a missing simulator)."""
    parser = argparse.ArgumentParser(prog="python -m amtc.envs.check",
                                     description="Check a world against the World protocol's contracts.")
    parser.add_argument("world", help="the world's name: car, point_maze, or one an --import registers")
    parser.add_argument("--seed", type=int, default=0, help="seed of the world and of the random actions")
    parser.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE_OR_FILE",
                        help="a module's name or a .py file whose import registers the world (repeatable)")
    args = parser.parse_args(argv)
    try:
        for target in args.imports:
            worlds.import_world_module(target)
        report = check_world(args.world, seed=args.seed)
    except WorldCheckError as error:
        for check in error.passed:
            print(f"ok    {check}: {error.details[check]}")
        for check, message in error.failures:
            print(f"FAIL  {check}: {message}")
        print(f"the {error.world} world failed {_checks(len(error.failures))} ({len(error.passed)} passed)")
        return 1
    except (ImportError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for check in report.passed:
        print(f"ok    {check}: {report.details[check]}")
    print(f"the {report.world} world passed all {len(report.passed)} checks in {report.seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
