"""Held-out evaluation of the student: fixed seeded cases, a deterministic policy, honest rates.

- Cases (:func:`make_eval_cases`): a start pose and a goal in free space on a layout, drawn only
  from ``numpy.random.default_rng(seed)``, so the same seed gives the same cases in every run and
  process. A run's held-out sets are drawn from its ``eval.seed``
  (:func:`amtc.experiment.builders.make_eval_sets`), the same in every run.
- Reachability: a case is kept only if its goal is connected to its start through the free
  space the car fits in (:func:`amtc.envs.reachability.is_reachable`); otherwise it is drawn again.
- Running (:func:`evaluate_student`): every case is attempted once by the policy as given (pass
  the bare actor, not an exploration wrapper), each in a
  :class:`amtc.envs.goal_reaching.GoalReachingEnv` reset to the case, so the observation and
  success are the env's. Several envs step in lock-step and one policy call serves all running
  attempts. An attempt ends when its env terminates (the car within ``success_radius`` of the
  goal) or truncates (after ``max_steps`` steps).
- Rates are per attempt: ``success_rate`` = successes / attempts (the public code divided by
  trials).
- Every attempt starts from a fresh reset (PyBullet state restored, the car at rest), so the
  result of a case does not depend on which env ran it or on ``num_envs``, as long as the
  policy's output for a row does not depend on the other rows of its batch.
- GIFs (:func:`save_attempts_gif`): the frames are the env's own top-down render, each captioned
  with the set, the attempt, the step and, on its last frame, hit or miss.
"""

from __future__ import annotations

import io
import logging
import math
import tempfile
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image
from tensordict import TensorDict, TensorDictBase

from amtc.envs import layouts
from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.envs.layouts import ARENA_HALF, Layout, RandomLayout
from amtc.envs.reachability import draw_reachable_goal
from amtc.envs.rendering import CAPTION_TEXT, draw_caption
from amtc.envs.rules import SUCCESS_RADIUS
from amtc.envs.world import resolve_layout
from amtc.envs.worlds import make_world, world_spec
from amtc.runs.files import UserError, atomic_write_bytes

logger = logging.getLogger(__name__)

_WORLD_SPAWN_MARGIN = 0.5
"""The smallest spawn margin a world accepts; a case's start needs at least this clearance."""

Policy = Callable[[TensorDict], TensorDict]


@dataclass(frozen=True)
class EvalCase:
    """One held-out attempt: the layout, the car's start pose (x, y, yaw) and the goal (x, y)."""

    layout: Layout
    start: tuple[float, float, float]
    goal: tuple[float, float]

    def __post_init__(self) -> None:
        try:
            layout = layouts.as_layout(self.layout)
            start = tuple(float(v) for v in self.start)
            goal = tuple(float(v) for v in self.goal)
        except (TypeError, ValueError) as error:
            raise ValueError(f"EvalCase needs boxes, (x, y, yaw) and (x, y): {error}") from error
        if len(start) != 3 or not all(math.isfinite(v) for v in start):
            raise ValueError(f"EvalCase start must be finite (x, y, yaw), got {self.start!r}")
        if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
            raise ValueError(f"EvalCase goal must be finite (x, y), got {self.goal!r}")
        object.__setattr__(self, "layout", layout)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)

    @property
    def distance(self) -> float:
        """Straight-line distance from the start to the goal (m)."""
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])


@dataclass(frozen=True, eq=False)
class EvalResult:
    """Summary and per-attempt outcomes of :func:`evaluate_student`, in the order of the cases."""

    success_rate: float
    """Successful attempts / attempts."""
    final_distance: float
    """Mean over attempts of the distance to the goal when the attempt ended (m)."""
    steps_to_goal: float
    """Mean steps of the successful attempts; NaN when none succeeded."""
    n_attempts: int
    attempt_success: np.ndarray
    """bool (n_attempts,)."""
    attempt_distance: np.ndarray
    """float64 (n_attempts,): final distance to the goal (m)."""
    attempt_steps: np.ndarray
    """int64 (n_attempts,): steps taken (``max_steps`` for a failure)."""
    attempt_collided: np.ndarray | None = None
    """bool (n_attempts,): whether the car touched a wall or a box during the attempt; None unless
    asked for (``contacts=True``)."""

    def as_dict(self) -> dict[str, Any]:
        """Plain Python values, for logs and JSON."""
        return {
            "success_rate": self.success_rate,
            "final_distance": self.final_distance,
            "steps_to_goal": self.steps_to_goal,
            "n_attempts": self.n_attempts,
            "attempt_success": self.attempt_success.tolist(),
            "attempt_distance": self.attempt_distance.tolist(),
            "attempt_steps": self.attempt_steps.tolist(),
            "attempt_collided": None if self.attempt_collided is None else self.attempt_collided.tolist(),
        }


# Cases -----------------------------------------------------------------------------------------


def _layout_source(layout: Any, n_boxes: int, box_gap: float) -> RandomLayout | Layout:
    if isinstance(layout, str) and layout == "random":
        return RandomLayout(n_boxes=n_boxes, gap=box_gap)
    return resolve_layout(layout)


def make_eval_cases(
    layout: Any,
    n: int,
    seed: int,
    *,
    n_boxes: int = 5,
    box_gap: float = 1.5,
    margin: float = 1.0,
    success_radius: float = SUCCESS_RADIUS,
    min_distance: float = 2.0,
    max_distance: float | None = None,
    max_tries: int = 1000,
    world: str = "car",
    maze: str = "UMaze",
) -> tuple[EvalCase, ...]:
    """``n`` reachable cases drawn from ``numpy.random.default_rng(seed)`` alone.

    In another world than the car's (``world``, ``maze``), ``layout``, ``n_boxes``, ``box_gap`` and
    ``margin`` are the car's and unused: the world draws the start (at rest, heading 0) and the
    goal (:meth:`amtc.envs.worlds.World.draw_goal`, from its free points and its own reachability)
    from the same generator, and every case's layout is the world's walls.

    ``layout``: ``"random"`` (a fresh ``RandomLayout(n_boxes, gap=box_gap)`` per case),
    ``"racetrack"``, ``"empty"``, a :class:`RandomLayout` or boxes. Start and goal are free
    points ``margin`` clear of walls and boxes, the start heading uniform in [-pi, pi); the goal
    lies between ``min_distance`` (which must exceed ``success_radius``) and ``max_distance``
    (None: no bound) from the start and is reachable from it (:func:`draw_reachable_goal`). A case
    that fails a check is drawn again, layout included, up to ``max_tries`` times.
    """
    if not (isinstance(n, int) and n > 0):
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    if not (math.isfinite(margin) and _WORLD_SPAWN_MARGIN <= margin < ARENA_HALF):
        raise ValueError(f"margin must be in [{_WORLD_SPAWN_MARGIN}, {ARENA_HALF}) m, got {margin!r}")
    if not (math.isfinite(success_radius) and success_radius > 0):
        raise ValueError(f"success_radius must be positive, got {success_radius!r}")
    if not (math.isfinite(min_distance) and min_distance > success_radius):
        raise ValueError(
            f"min_distance ({min_distance!r}) must be finite and exceed "
            f"success_radius ({success_radius})"
        )
    if max_distance is not None and not max_distance > min_distance:
        raise ValueError(f"max_distance ({max_distance!r}) must exceed min_distance ({min_distance})")
    if not (isinstance(max_tries, int) and max_tries > 0):
        raise ValueError(f"max_tries must be a positive integer, got {max_tries!r}")
    if world != "car":
        return _world_cases(world, maze, n, seed, min_distance, max_distance, max_tries)
    source = _layout_source(layout, n_boxes, box_gap)
    rng = np.random.default_rng(seed)
    cases = []
    for number in range(n):
        for _ in range(max_tries):
            boxes = source.sample(rng) if isinstance(source, RandomLayout) else source
            x, y = layouts.sample_free_point(boxes, rng, margin)
            yaw = float(rng.uniform(-math.pi, math.pi))
            goal = draw_reachable_goal(boxes, rng, (x, y), margin, min_distance, max_distance)
            if goal is not None:
                cases.append(EvalCase(boxes, (x, y, yaw), goal))
                break
        else:
            raise ValueError(
                f"case {number}: no reachable start and goal {min_distance}-{max_distance} m apart "
                f"with margin {margin} m found in {max_tries} tries"
            )
    return tuple(cases)


def _world_cases(world: str, maze: str, n: int, seed: int, min_distance: float, max_distance: float | None,
                 max_tries: int) -> tuple[EvalCase, ...]:
    """:func:`make_eval_cases` in a world other than the car's."""
    body, _ = make_world(world, maze=maze)
    body.rng = rng = np.random.default_rng(seed)
    cases = []
    try:
        for number in range(n):
            for _ in range(max_tries):
                start = body.sample_free_point(body.spawn_margin)
                goal = body.draw_goal(rng, start, body.spawn_margin, min_distance, max_distance)
                if goal is not None:
                    cases.append(EvalCase(body.layout, (start[0], start[1], 0.0), goal))
                    break
            else:
                raise ValueError(f"case {number}: no reachable start and goal {min_distance}-{max_distance} m "
                                 f"apart found in the {world} world in {max_tries} tries")
    finally:
        body.close()
    return tuple(cases)


# Running ---------------------------------------------------------------------------------------

StepObserver = Callable[[GoalReachingEnv, int, "bool | None"], None]
"""Called with (env, case index, outcome) after each reset and each step; the outcome is None
while the attempt runs, then whether the env said it succeeded."""


def _check_run_arguments(
    cases: Sequence[EvalCase], max_steps: int, success_radius: float, num_envs: int
) -> None:
    if not (isinstance(max_steps, int) and max_steps > 0):
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    if not (math.isfinite(success_radius) and success_radius > 0):
        raise ValueError(f"success_radius must be positive, got {success_radius!r}")
    if not (isinstance(num_envs, int) and num_envs > 0):
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    if len(cases) == 0:
        raise ValueError("cases is empty")
    for number, case in enumerate(cases):
        if not isinstance(case, EvalCase):
            raise ValueError(f"case {number} is not an EvalCase: {case!r}")
        if case.distance <= success_radius:
            raise ValueError(
                f"case {number}: the goal is within success_radius ({success_radius} m) of the start"
            )


def _actions(
    policy: Policy, observations: list[dict[str, np.ndarray]], device: torch.device
) -> np.ndarray:
    """One policy call for all running attempts: (B, 2) float64 actions on the CPU."""
    batch = len(observations)
    td = TensorDict(
        {
            "state": torch.from_numpy(np.stack([o["state"] for o in observations])),
            "occupancy": torch.from_numpy(np.stack([o["occupancy"] for o in observations])),
        },
        batch_size=[batch],
    ).to(device)
    with torch.no_grad():
        out = policy(td)
    if not isinstance(out, TensorDictBase) or "action" not in out.keys():
        raise ValueError("policy must return a TensorDict with an 'action' entry")
    action = out.get("action")
    if tuple(action.shape) != (batch, 2):
        raise ValueError(f"policy 'action' must have shape ({batch}, 2), got {tuple(action.shape)}")
    return action.detach().to("cpu", torch.float64).numpy()


class EvalEnvPool:
    """The envs of evaluation, kept from one evaluation to the next (``close`` when done).

    Every attempt starts from a reset to its case, so which env runs it does not change its
    result; building the PyBullet worlds anew took 0.4 s of each evaluation of 8 envs. With
    ``maps=False`` the envs draw no maps, for students that read the state alone.
    """

    def __init__(self, num_envs: int, max_steps: int, success_radius: float, maps: bool = True,
                 world: str = "car", maze: str = "UMaze"):
        self.max_steps, self.success_radius = max_steps, success_radius
        self.world, self.maze = world, maze
        self.envs = [_make_env(max_steps, success_radius, maps=maps, world=world, maze=maze)
                     for _ in range(num_envs)]

    def take(self, count: int, max_steps: int, success_radius: float) -> list[GoalReachingEnv]:
        if (max_steps, success_radius) != (self.max_steps, self.success_radius) or count > len(self.envs):
            raise ValueError(f"this pool holds {len(self.envs)} envs of {self.max_steps} steps and radius "
                             f"{self.success_radius}, asked for {count} of {max_steps} and {success_radius}")
        return self.envs[:count]

    def close(self) -> None:
        for env in self.envs:
            env.close()
        self.envs = []


def _make_env(max_steps: int, success_radius: float, render: bool = False, maps: bool = True,
              world: str = "car", maze: str = "UMaze") -> GoalReachingEnv:
    if world != "car":
        return GoalReachingEnv(world=world, maze=maze, max_steps=max_steps, success_radius=success_radius,
                               render_mode="rgb_array" if render else None, maps=maps)
    return GoalReachingEnv(layout="empty", max_steps=max_steps, success_radius=success_radius,
                           spawn_margin=_WORLD_SPAWN_MARGIN, render_mode="rgb_array" if render else None, maps=maps)


def _run(
    policy: Policy,
    cases: Sequence[EvalCase],
    max_steps: int,
    success_radius: float,
    num_envs: int,
    device: torch.device,
    observer: StepObserver | None = None,
    pool: EvalEnvPool | None = None,
    contacts: bool = False,
    world: str = "car",
    maze: str = "UMaze",
) -> EvalResult:
    """Attempt every case once, ``num_envs`` envs in lock-step, one policy call a step (the envs
    from ``pool`` when given, else built for this call); with ``contacts``, note each attempt's
    collisions too."""
    count = len(cases)
    success = np.zeros(count, dtype=bool)
    collided = np.zeros(count, dtype=bool)
    distance = np.zeros(count, dtype=np.float64)
    steps = np.zeros(count, dtype=np.int64)
    envs: list[GoalReachingEnv] = []
    pending = deque(range(count))
    running: list[int | None] = []
    observations: list[dict[str, np.ndarray] | None] = []

    def start(slot: int) -> None:
        number = pending.popleft()
        case = cases[number]
        observations[slot], _ = envs[slot].reset(
            options={"layout": case.layout, "pose": case.start, "goal": case.goal}
        )
        running[slot] = number
        if observer is not None:
            observer(envs[slot], number, None)

    pooled = pool is not None and observer is None
    try:
        if pooled:
            envs.extend(pool.take(min(num_envs, count), max_steps, success_radius))
        for slot in range(min(num_envs, count)):
            if not pooled:
                envs.append(_make_env(max_steps, success_radius, render=observer is not None, world=world, maze=maze))
            running.append(None)
            observations.append(None)
            start(slot)
        while any(number is not None for number in running):
            active = [slot for slot, number in enumerate(running) if number is not None]
            actions = _actions(policy, [observations[slot] for slot in active], device)
            for slot, action in zip(active, actions):
                env, number = envs[slot], running[slot]
                observations[slot], _, terminated, truncated, info = env.step(action)
                ended = terminated or truncated
                if contacts and env.world.touching():
                    collided[number] = True
                if observer is not None:
                    observer(env, number, info["success"] if ended else None)
                if ended:
                    success[number], distance[number] = info["success"], info["distance"]
                    steps[number] = env.world.steps
                    running[slot] = None
                    if pending:
                        start(slot)
    finally:
        if not pooled:
            for env in envs:
                env.close()
    return EvalResult(
        success_rate=float(success.mean()),
        final_distance=float(distance.mean()),
        steps_to_goal=float(steps[success].mean()) if success.any() else math.nan,
        n_attempts=count,
        attempt_success=success,
        attempt_distance=distance,
        attempt_steps=steps,
        attempt_collided=collided if contacts else None,
    )


def evaluate_student(
    policy: Policy,
    cases: Sequence[EvalCase],
    *,
    max_steps: int = 375,
    success_radius: float = SUCCESS_RADIUS,
    num_envs: int = 8,
    device: str | torch.device = "cpu",
    pool: EvalEnvPool | None = None,
    contacts: bool = False,
    world: str = "car",
    maze: str = "UMaze",
) -> EvalResult:
    """Attempt every case once with a deterministic ``policy`` and summarise per attempt.

    ``policy`` takes a TensorDict of batch [B] with ``state`` float32 (B, 9) and ``occupancy``
    uint8 (B, 3, 75, 75) on ``device`` and returns a TensorDict with ``action`` (B, 2)
    [throttle, steer]; it is called under ``torch.no_grad()``, once per lock-step of up to
    ``num_envs`` attempts. ``pool`` (:class:`EvalEnvPool`) lends the envs, for a caller that
    evaluates again and again. With ``contacts`` the result also says which attempts touched a wall
    or a box (:meth:`amtc.envs.world.CarWorld.touching` after every step); nothing else changes.
    """
    _check_run_arguments(cases, max_steps, success_radius, num_envs)
    result = _run(policy, cases, max_steps, success_radius, num_envs, torch.device(device), pool=pool,
                  contacts=contacts, world=world, maze=maze)
    logger.debug(
        "evaluated %d attempts: success rate %.3f, final distance %.2f m, steps to goal %.1f",
        result.n_attempts, result.success_rate, result.final_distance, result.steps_to_goal,
    )
    return result


# GIFs ------------------------------------------------------------------------------------------

HIT = (120, 230, 120)
MISS = (255, 150, 100)
"""Colours of "hit" and "miss" in a GIF caption."""


class GifPathError(UserError, ValueError):
    """A GIF path that cannot be written: checked before any attempt runs."""


def check_gif_path(path: str | Path) -> Path:
    """``path`` if a GIF can be written there; else a :class:`GifPathError` saying why."""
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise GifPathError(f"the GIF path must end in .gif, got {str(path)!r}")
    if path.is_dir():
        raise GifPathError(f"the GIF path {path} is a folder; name a .gif file")
    folder = path.parent
    if not folder.is_dir():
        raise GifPathError(f"cannot write the GIF {path}: folder {folder} does not exist")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise GifPathError(f"cannot write the GIF {path}: no file can be created in {folder} "
                           f"({error.strerror})") from error
    return path


def _caption(
    set_name: str, attempt: int, attempts: int, step: int, max_steps: int, outcome: bool | None
) -> list[tuple[str, tuple[int, int, int]]]:
    segments = [(f"{set_name} goal {attempt}/{attempts}".strip(), CAPTION_TEXT),
                (f"step {step}/{max_steps}", CAPTION_TEXT)]
    if outcome is not None:
        segments.append(("hit" if outcome else "miss", HIT if outcome else MISS))
    return segments


def save_attempts_gif(
    policy: Policy,
    cases: Sequence[EvalCase] | Mapping[str, Sequence[EvalCase]],
    path: str | Path,
    *,
    max_steps: int = 375,
    success_radius: float = SUCCESS_RADIUS,
    device: str | torch.device = "cpu",
    every: int = 2,
    world: str = "car",
    maze: str = "UMaze",
) -> Path:
    """Run ``cases`` one after another and write an animated GIF of the env's top-down frames.

    ``cases``: a sequence, or a mapping from a set name (e.g. "held-out") to its cases, which
    names the set in the captions. A frame every ``every`` steps (and at each attempt's start and
    end) shows the layout, the goal and its success radius, the start, the path so far and the
    car, captioned with the set, the attempt, the step and, at the end, hit or miss; each
    attempt's last frame is held for a second. The path is checked before any attempt runs and
    the file is written atomically. Returns the path written.
    """
    path = check_gif_path(path)
    named = dict(cases) if isinstance(cases, Mapping) else {"": cases}
    flat = [case for group in named.values() for case in group]
    labels = [(name, number + 1, len(group))
              for name, group in named.items() for number in range(len(group))]
    _check_run_arguments(flat, max_steps, success_radius, 1)
    if not (isinstance(every, int) and every > 0):
        raise ValueError(f"every must be a positive integer, got {every!r}")
    frames: list[Image.Image] = []
    durations: list[int] = []
    frame_ms = max(int(round(1000 * every * world_spec(world, maze).time_step)), 20)

    def record(env: GoalReachingEnv, number: int, outcome: bool | None) -> None:
        step = env.world.steps
        if outcome is None and step % every != 0:
            return
        caption = _caption(*labels[number], step, max_steps, outcome)
        frames.append(Image.fromarray(draw_caption(env.render(), caption)))
        durations.append(frame_ms if outcome is None else 1000)

    _run(policy, flat, max_steps, success_radius, 1, torch.device(device), observer=record, world=world, maze=maze)
    data = io.BytesIO()
    frames[0].save(data, format="GIF", save_all=True, append_images=frames[1:],
                   duration=durations, loop=0)
    atomic_write_bytes(path, data.getvalue())
    logger.info("wrote %d frames of %d attempts to %s", len(frames), len(flat), path)
    return path
