"""GoalReaching-v0: the student alone, driving to a goal sampled in free space.

This is the no-curriculum baseline's env and the evaluation env: the same world and observations
as the student of :mod:`amtc.envs.teacher_student_v0`, with goals drawn uniformly from the free
space instead of set by a teacher. The car's env is described below; ``world="point_maze"`` puts
Gymnasium-Robotics' PointMaze ball in its place (its spaces from
:func:`amtc.envs.point_maze.point_maze_spec`).

## Action Space
``Box([0, -0.6], [1, 0.6], float32)``: [throttle, steer (rad)]. Finite values outside the box are
clipped; NaN, inf, a shape other than (2,) or what is not real numbers (strings, booleans,
complex numbers, objects) raise ``ValueError`` before anything changes, in every world
(:func:`amtc.envs.worlds.check_world_action`).

## Observation Space
``observation_format`` picks one of two forms:

- ``"student"`` (default): ``Dict(state: Box(9,) float32, occupancy: Box(0, 1, (3, 75, 75),
  uint8))``: ``state`` = [x, y, roll/pi, pitch/pi, yaw/pi, vx, vy, gx, gy] and ``occupancy`` =
  the top-down maps [car, obstacles, goal disc] (see :mod:`amtc.envs.raster`), as the game's
  student sees them.
- ``"goal_dict"``: the Gymnasium-Robotics goal-env convention, for any hindsight (HER)
  implementation: ``Dict(observation: Box(7,) float32, achieved_goal: Box(2,) float64,
  desired_goal: Box(2,) float64)``. ``observation`` = the first seven values of ``state`` (the car
  without the goal), ``achieved_goal`` = the car's (x, y) and ``desired_goal`` = the goal (x, y),
  both exactly as success is decided on (float64), bounded as the student's goal is (the world
  spec's ``observation_bound``: the car's map, 12 m, or the maze with its outer walls; only a
  physics blow-up could take the car past it, and the achieved goal is then clipped). No maps:
  in the empty arena they add nothing the state does not hold.

## Goal-dict methods
With ``observation_format="goal_dict"`` the env (a :class:`GoalDictReachingEnv`, which
``GoalReachingEnv(...)`` and ``gymnasium.make`` build for that form) offers the methods a HER
buffer calls (e.g. Stable-Baselines3's ``HerReplayBuffer``), vectorised over leading batch
dimensions. The default form has neither: libraries take an env with ``compute_reward`` for a
goal env (SB3's ``check_env`` then asks for the goal-dict keys).

- ``compute_reward(achieved_goal, desired_goal, info)``: ``success_reward`` where
  :func:`amtc.envs.rules.reached` holds (distance <= ``success_radius``), else
  ``failure_reward``; for a real step it equals the step's reward.
- ``compute_terminated(achieved_goal, desired_goal, info)``: whether the goal is reached, the
  step's ``terminated``.

``info`` is ignored (the reward depends on the two goals alone) and may be None or a list of
dicts.

## Rewards
``success_reward`` (+5) on the step that brings the car within ``success_radius`` of the goal
(:func:`amtc.envs.rules.reached`), else ``failure_reward`` (0).

## Starting State
A fresh layout from ``layout`` and the car at rest at a free point, heading uniform in
[-pi, pi); the goal a free point ``goal_margin`` clear of walls and boxes and farther than
``success_radius`` from the start. With ``goal_distance=(low, high)`` the goal is drawn as the
held-out goals are (:func:`amtc.envs.reachability.draw_reachable_goal`): between ``low`` and
``high`` m from the start and reachable from it. ``reset(options=...)`` may fix ``goal`` (x, y),
``pose`` (x, y, yaw) and ``layout`` (boxes; the maze takes and ignores it); a given goal must lie
in the free space, strictly outside every box and inside the walls (``ValueError`` otherwise).
Another option is a ``ValueError`` that lists those the world's reset takes.

## Episode End
``terminated`` on success; ``truncated`` after ``max_steps`` (375) steps. Stepping a finished
episode raises ``RuntimeError``: call ``reset()`` first.

## Info
``distance`` (to the goal, m), ``success`` (bool), ``goal`` (x, y).

## Arguments
``layout`` (None: "random"; the car's only), ``max_steps`` (375), ``success_radius`` (1.0),
``success_reward`` (5.0), ``failure_reward`` (0.0), ``goal_margin`` (None: 1.0 for the car, the world's spawn margin
else), ``spawn_margin`` (None: 1.0 for the car, the clearance a start, drawn or given as
``pose``, keeps from walls and boxes, at least 0.5; 0.25 m inside its cell for the maze),
``world`` ("car" or "point_maze"), ``maze`` ("UMaze", "Open", "Medium" or "Large"; another world takes only
the default or None), ``render_mode`` (None, "rgb_array": ``render()`` returns the picture, or "human": the
picture shown in a matplotlib figure at every reset, step and ``render()``, which returns None; a
non-interactive backend such as Agg only keeps the figure), ``observation_format`` ("student" or
"goal_dict"), ``maps`` (True; False leaves
``occupancy`` all zeros, for learners that read the state alone), ``goal_distance`` (None: goals
anywhere in the free space; or ``(low, high)`` m with ``success_radius < low < high``: goals that
far from the start and reachable, as the held-out goals, so that a student alone trains on goals
within reach; in the empty arena a free-space goal lies about 10 m away on average).

## Version History
- v0: first release.
- v0, goal-dict form: ``observation_format="goal_dict"`` with ``compute_reward`` and
  ``compute_terminated``; the default form is unchanged.
- v0, ``maps`` argument (``False``: no maps drawn); the default is unchanged.
- v0, ``goal_distance`` argument; the default is unchanged.
- v0, ``world`` and ``maze`` arguments (PointMaze); the car's env is unchanged.
- v0, ``render_mode="human"``; ``compute_reward`` / ``compute_terminated`` only in the goal-dict form,
  whose goals are now bounded; a ``maze`` outside ``point_maze`` is refused (it was ignored).
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from amtc.envs.observations import CAR_SPEC
from amtc.envs.rendering import RENDER_MODES, FrameWindow, check_render_mode
from amtc.envs.rules import STUDENT_FAILURE_REWARD, STUDENT_SUCCESS_REWARD, SUCCESS_RADIUS, distance_to_goal, reached
from amtc.envs.world import check_seed
from amtc.envs.worlds import WorldSpec, check_reset_options, check_world_name, make_world

STUDENT = "student"
GOAL_DICT = "goal_dict"
OBSERVATION_FORMATS = (STUDENT, GOAL_DICT)


def goal_dict_space(spec: WorldSpec = CAR_SPEC) -> spaces.Dict:
    """The ``"goal_dict"`` form's space (see the module docstring): goals within the spec's
    ``observation_bound``, as the student's are."""
    body = spec.teacher_space()["state"]
    bound = np.array(spec.observation_bound, np.float64)
    return spaces.Dict(
        {
            "observation": spaces.Box(body.low, body.high, dtype=np.float32),
            "achieved_goal": spaces.Box(-bound, bound, dtype=np.float64),
            "desired_goal": spaces.Box(-bound, bound, dtype=np.float64),
        }
    )


class GoalReachingEnv(gym.Env):
    """The student alone; see the module docstring. ``observation_format="goal_dict"`` builds a
    :class:`GoalDictReachingEnv`."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 30}

    def __new__(cls, *args: Any, **kwargs: Any):
        """The goal-dict form is a subclass, so that only it has ``compute_reward``: libraries take
        an env that has it for a goal env (the registered entry point is this class)."""
        if cls is GoalReachingEnv and _observation_format(args, kwargs) == GOAL_DICT:
            cls = GoalDictReachingEnv
        return super().__new__(cls)

    def __init__(
        self,
        layout: Any = None,
        max_steps: int = 375,
        success_radius: float = SUCCESS_RADIUS,
        success_reward: float = STUDENT_SUCCESS_REWARD,
        failure_reward: float = STUDENT_FAILURE_REWARD,
        goal_margin: float | None = None,
        spawn_margin: float | None = None,
        render_mode: str | None = None,
        observation_format: str = STUDENT,
        maps: bool = True,
        goal_distance: tuple[float, float] | None = None,
        world: str = "car",
        maze: str | None = "UMaze",
    ):
        self._window = FrameWindow("GoalReaching-v0")
        if not (isinstance(max_steps, int) and max_steps > 0):
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        for name, value in (("success_radius", success_radius), ("success_reward", success_reward),
                            ("failure_reward", failure_reward)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
        if not (math.isfinite(success_radius) and success_radius > 0):
            raise ValueError(f"success_radius must be positive, got {success_radius!r}")
        if not all(math.isfinite(v) for v in (success_reward, failure_reward)):
            raise ValueError("success_reward and failure_reward must be finite")
        check_world_name(world)
        if world != "car" and layout is not None:
            raise ValueError(f"layout is the car world's; the {world} world has none (got {layout!r})")

        check_render_mode(render_mode)
        if not isinstance(observation_format, str) or observation_format not in OBSERVATION_FORMATS:
            raise ValueError(f"observation_format must be one of {OBSERVATION_FORMATS}, got {observation_format!r}")
        if (observation_format == GOAL_DICT) != isinstance(self, GoalDictReachingEnv):
            raise ValueError(f"observation_format {observation_format!r} does not match {type(self).__name__}: "
                             "build GoalReachingEnv, which picks the class")
        self.goal_distance = _goal_distance(goal_distance, float(success_radius))
        self.world, self.world_spec = make_world(world, layout="random" if layout is None else layout, maze=maze,
                                                 spawn_margin=spawn_margin, maps=maps)
        if goal_margin is None:
            goal_margin = 1.0 if world == "car" else self.world.spawn_margin
        if not 0 < goal_margin < min(self.world_spec.half_extent):
            self.world.close()
            raise ValueError(f"goal_margin must be in (0, {min(self.world_spec.half_extent)}), got {goal_margin!r}")
        self.max_steps = max_steps
        self.success_radius = float(success_radius)
        self.success_reward = float(success_reward)
        self.failure_reward = float(failure_reward)
        self.goal_margin = float(goal_margin)
        self.render_mode = render_mode
        self.observation_format = observation_format
        self.observation_space = (goal_dict_space(self.world_spec) if observation_format == GOAL_DICT
                                  else self.world_spec.student_space())
        self.action_space = self.world_spec.action_space()
        self.goal: tuple[float, float] = (0.0, 0.0)
        self._ended = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        known = getattr(self.world, "reset_options", None)
        options = dict(options or {}) if known is None else check_reset_options(options, ("goal", *known))
        super().reset(seed=check_seed(seed))
        goal = options.pop("goal", None)
        self.world.reset(seed=seed, options=options)
        self.goal = self._goal(goal)
        self._ended = False
        self._show()
        return self._observation(), self._info()

    def _goal(self, goal) -> tuple[float, float]:
        if goal is not None:
            try:
                gx, gy = (float(v) for v in goal)
            except (TypeError, ValueError) as error:
                raise ValueError(f"goal must be (x, y), got {goal!r}") from error
            if not (math.isfinite(gx) and math.isfinite(gy)):
                raise ValueError(f"goal must be finite, got {goal!r}")
            if self.world.clearance(gx, gy) <= 0:
                raise ValueError(f"goal ({gx}, {gy}) is not in the free space (inside a box or outside the walls)")
            return gx, gy
        start = self.world.position
        if self.goal_distance is not None:
            for _ in range(1000):
                drawn = self.world.draw_goal(self.world.rng, start, self.goal_margin, *self.goal_distance)
                if drawn is not None:
                    return drawn
            raise ValueError(f"no reachable free goal {self.goal_distance} m from the start was found")
        for _ in range(1000):
            gx, gy = self.world.sample_free_point(self.goal_margin)
            if math.hypot(gx - start[0], gy - start[1]) > self.success_radius:
                return gx, gy
        raise ValueError("no free goal farther than success_radius from the start was found")

    def distance(self) -> float:
        return distance_to_goal(self.world.position, self.goal)

    def step(self, action):
        if self._ended:
            raise RuntimeError("the episode has ended (terminated or truncated): call reset() first")
        self.world.step(action)
        success, _ = reached(self.world.position, self.goal, self.success_radius)
        reward = self.success_reward if success else self.failure_reward
        truncated = not success and self.world.steps >= self.max_steps
        self._ended = success or truncated
        self._show()
        return self._observation(), reward, success, truncated, self._info()

    def _observation(self) -> dict[str, np.ndarray]:
        if self.observation_format == GOAL_DICT:
            body, goals = self.observation_space["observation"], self.observation_space["achieved_goal"]
            return {
                "observation": np.clip(self.world.state(), body.low, body.high),
                "achieved_goal": np.clip(np.asarray(self.world.position, dtype=np.float64), goals.low, goals.high),
                "desired_goal": np.asarray(self.goal, dtype=np.float64),
            }
        return self.world_spec.student_observation(self.world, self.goal, self.success_radius)

    def _info(self) -> dict[str, Any]:
        success, distance = reached(self.world.position, self.goal, self.success_radius)
        return {
            "distance": distance,
            "success": success,
            "goal": np.asarray(self.goal, dtype=np.float32),
        }

    def state_dict(self) -> dict:
        """The attempt in progress, world included, for an exact resume."""
        return {"world": self.world.state_dict(), "goal": self.goal, "ended": self._ended}

    def load_state_dict(self, state: dict) -> None:
        self.world.load_state_dict(state["world"])
        self.goal = tuple(state["goal"])
        self._ended = state["ended"]

    def render(self):
        """The picture (480, 480, 3) with ``"rgb_array"``; with ``"human"`` it is shown, and None."""
        if self.render_mode == "rgb_array":
            return self.world.render(goal=self.goal, goal_radius=self.success_radius)
        self._show()
        return None

    def _show(self) -> None:
        """With ``render_mode="human"``, the picture now in the env's figure."""
        if self.render_mode == "human":
            self._window.show(self.world.render(goal=self.goal, goal_radius=self.success_radius))

    def close(self):
        self._window.close()
        self.world.close()


class GoalDictReachingEnv(GoalReachingEnv):
    """``GoalReachingEnv(observation_format="goal_dict")``: the form with the goal-env methods a HER
    buffer calls (the module docstring's "Goal-dict methods")."""

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """The step reward for each (achieved, desired) pair, vectorised over leading dimensions."""
        success = self.compute_terminated(achieved_goal, desired_goal, info)
        return np.where(success, self.success_reward, self.failure_reward)

    def compute_terminated(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """Whether each achieved goal reaches its desired goal (:func:`reached`), as ``step`` decides."""
        achieved, desired = _goal_pairs(achieved_goal, desired_goal)
        success = [reached(a, d, self.success_radius)[0] for a, d in zip(achieved, desired)]
        return np.array(success, dtype=bool).reshape(np.shape(achieved_goal)[:-1])


def _observation_format(args: tuple, kwargs: dict) -> Any:
    """The ``observation_format`` a ``GoalReachingEnv(*args, **kwargs)`` call asks for (its default
    when the call binds no arguments; ``__init__`` then names what is wrong)."""
    try:
        bound = inspect.signature(GoalReachingEnv.__init__).bind(None, *args, **kwargs)
    except TypeError:
        return STUDENT
    return bound.arguments.get("observation_format", STUDENT)


def _goal_distance(value: Any, success_radius: float) -> tuple[float, float] | None:
    """``goal_distance`` checked: None, or finite (low, high) with success_radius < low < high."""
    if value is None:
        return None
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"goal_distance must be None or a (low, high) pair in metres, got {value!r}") from error
    if not (math.isfinite(low) and math.isfinite(high) and success_radius < low < high):
        raise ValueError(f"goal_distance must be finite (low, high) with success_radius ({success_radius}) "
                         f"< low < high, got {value!r}")
    return low, high


def _goal_pairs(achieved_goal, desired_goal) -> tuple[np.ndarray, np.ndarray]:
    """The two goal arrays as (N, 2) float64, after checking they are (..., 2) of one shape."""
    achieved = np.asarray(achieved_goal, dtype=np.float64)
    desired = np.asarray(desired_goal, dtype=np.float64)
    if achieved.shape != desired.shape or achieved.ndim == 0 or achieved.shape[-1] != 2:
        raise ValueError(f"achieved_goal and desired_goal must both have shape (..., 2), got "
                         f"{achieved.shape} and {desired.shape}")
    return achieved.reshape(-1, 2), desired.reshape(-1, 2)
