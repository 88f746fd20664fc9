"""
# Teacher-Student

| Import             | `from amtc import teacher_student_v0`                    |
|--------------------|----------------------------------------------------------|
| Actions            | Continuous                                               |
| Parallel API       | No                                                       |
| Agents             | `agents= ['teacher_0', ..., 'teacher_{n-1}', 'student_0']` |
| Agents             | n_teachers + 1                                           |
| Action Shape       | (2,)                                                     |
| Action Values      | Box([0, -0.6], [1, 0.6])                                 |
| Observation Shape  | Dict(state: (7,) / (9,), occupancy: (2,75,75) / (3,75,75)) |
| Observation Values | state: bounded floats, occupancy: {0, 1}                 |
| Shared formats     | `observation_format="shared"` / `"shared_flat"`: one space for all |

The adversarial multi-teacher curriculum game (Adversarial Multi-Teacher Curriculum Design with
Traces, 2023) over one resettable world: the car (:class:`amtc.envs.world.CarWorld`, the default;
everything below describes it) or Gymnasium-Robotics' PointMaze (``world="point_maze"``,
:class:`amtc.envs.point_maze.PointMazeWorld`), or a world of one's own
(:class:`amtc.envs.worlds.World`). Teachers set goals for a goal-conditioned student by driving
there; a teacher scores when the student then fails to reach its goal, the student scores when
it succeeds.

An episode is ``N * m`` trials (``N = n_teachers``, ``m = goals_per_teacher``). Trial ``k``:

1. The world draws a fresh start state (car pose and, for ``layout="random"``, obstacles) from
   its seeded generator, and the game takes an exact snapshot of it.
2. Teacher ``k // m`` drives the car for exactly ``teacher_steps`` steps. The goal is the car's
   position after its last action (plus a random offset if ``goal_offset`` is set).
3. The world is restored to the exact start state, and the student drives, conditioned on the
   goal, until it is within ``success_radius`` of the goal (checked after each of its steps) or
   its ``student_steps`` run out.

So the turn order is ``teacher_0`` x ``teacher_steps``, ``student_0`` x (1 to ``student_steps``),
repeated ``m`` times per teacher, teachers in order (for ``n_teachers=2, goals_per_teacher=2``:
teacher_0, teacher_0, teacher_1, teacher_1, each followed by the student).

### Action Space

Every agent drives the same car with ``Box([0, -0.6], [1, 0.6], (2,), float32)``: throttle in
[0, 1] and steering angle in [-0.6, 0.6] rad (:func:`amtc.envs.observations.action_space`). Finite
values outside the box are clipped. NaN, inf, a shape other than (2,) or an action that is not
real numbers (strings, booleans, complex numbers, objects) raise ``ValueError``, and the game is
left exactly as it was; every world checks its actions so
(:func:`amtc.envs.worlds.check_world_action`). An agent that is done must step with ``None``
(PettingZoo's dead step); anything else raises ``ValueError``.

### Observation Space

A dict per agent (:mod:`amtc.envs.observations`):

- Teachers (:func:`~amtc.envs.observations.teacher_space`): ``state`` float32 (7,)
  ``[x, y, roll/pi, pitch/pi, yaw/pi, vx, vy]`` and ``occupancy`` uint8 (2, 75, 75), a north-up
  binary map of the arena: channels [car, obstacles].
- Student (:func:`~amtc.envs.observations.student_space`): ``state`` float32 (9,), the same seven
  values then the goal ``[gx, gy]``, and ``occupancy`` uint8 (3, 75, 75): [car, obstacles, goal
  disc of radius ``success_radius``].

Libraries that need one space for every agent (Tianshou's ``PettingZooEnv``, SuperSuit, parameter
sharing) get it with ``observation_format`` (:mod:`amtc.envs.shared_observations`); every agent
then has an equal space and sees its own observation above, padded:

- ``"shared"``: ``Dict(occupancy uint8 (3, 75, 75), role float32 (N + 1,), state float32 (9,))``.
  A teacher's ``state[7:9]`` (the goal) and ``occupancy[2]`` (the goal disc) are exactly zero;
  every other entry is the agent's own observation above. ``role`` is one-hot at the agent's
  index in ``possible_agents``: ``role[i] = 1`` for ``teacher_i``, ``role[N] = 1`` for the
  student, all else 0.
- ``"shared_flat"``: the same values as one float32 ``Box`` of ``3 * 75 * 75 + N + 1 + 9``, in
  :func:`gymnasium.spaces.flatten` order: ``occupancy`` (channel, row, column), ``role``,
  ``state``. ``gymnasium.spaces.unflatten(shared_space(N), flat)`` (from
  :mod:`amtc.envs.shared_observations`) gives the ``Dict`` back.

``observe(agent)`` is valid for every agent at every turn:

- The agent whose turn it is sees the world now.
- An agent waiting for its turn sees what it saw right after its own last action of this
  episode (a teacher: the car where it set its goal; the student: where its last attempt ended,
  with that attempt's goal). So the observation read right after an agent's action is always
  the true outcome of that action, even when the game has moved on to another trial.
- An agent that has not acted yet in this episode sees the world now; for the student that is
  with the goal at the current trial's start position, since no goal is set yet.

Each call returns new arrays (the world caches the car's pose and map channel per physics step,
and its goal channel per goal, so a call costs microseconds). An unknown agent raises
``ValueError``.

### Rewards

Sparse: one reward per trial for each of the two players of the trial, given on the step that
ends the trial (the student's last step). If the student succeeded, the student gets
``student_success_reward`` (+5) and the teacher who set the goal ``teacher_success_reward``
(-5); otherwise the student gets ``student_failure_reward`` (0) and that teacher
``teacher_failure_reward`` (+5). ``rewards`` holds the rewards of the latest step only and is
cleared on every step; ``last()`` returns each agent's sum since its own previous action (the
PettingZoo ``_cumulative_rewards``). A teacher's reward thus arrives long after its last action
of the trial: a trainer must give it to that final transition and mark it terminal.

### Starting State

Each trial starts from a new start state drawn by the world: the car at rest, heading uniform in
[-pi, pi), at a point of the free space at least ``spawn_margin`` (1 m) from every wall and box;
with ``layout="random"`` a new obstacle layout too. ``reset(seed=...)`` seeds the world's one
generator, from which every start state and goal offset of the episode is drawn; the same seed
and the same actions give the same episode. ``options`` is accepted and ignored.

### Episode End

After the student's attempt of the last trial (``N * m`` trials), every agent is terminated at
once, so no agent is ever selected again after it is done. Terminations, not truncations: the
episode is a fixed number of trials, and its end is the end of the game, not a time limit cut
short (a trainer bootstraps nothing across it). Each agent then takes one dead step (``None``),
starting with the student; after the last, ``agents`` is empty, and ``step()`` or ``last()``
raises ``RuntimeError`` until ``reset()``.

### Arguments

``` python
teacher_student_v0.env(n_teachers=1, goals_per_teacher=4, teacher_steps=250, student_steps=375,
                       success_radius=1.0, student_success_reward=5.0,
                       student_failure_reward=0.0, teacher_success_reward=-5.0,
                       teacher_failure_reward=5.0, layout=None, goal_offset=None,
                       render_mode=None, observation_format="per_agent", maps=True,
                       world="car", maze="UMaze", start_noise=0.0)
```

- ``n_teachers``: number of teachers N (>= 1).
- ``goals_per_teacher``: goals m each teacher sets per episode (>= 1).
- ``teacher_steps``: steps a teacher drives to set a goal (>= 1).
- ``student_steps``: the most steps the student gets per goal (>= 1).
- ``success_radius``: distance to the goal that counts as reaching it (m, > 0).
- ``student_success_reward``, ``student_failure_reward``, ``teacher_success_reward`` (the
  student succeeded on the teacher's goal), ``teacher_failure_reward``: finite numbers.
- ``layout``: passed to :class:`~amtc.envs.world.CarWorld`: ``"random"`` (what None means),
  ``"racetrack"``, ``"empty"``, a :class:`~amtc.envs.layouts.RandomLayout` or a list of boxes;
  other worlds take none.
- ``goal_offset``: ``None`` (default) or ``(low, high)``: the goal gets ``+U(low, high)`` m on
  each axis, then is clamped to ``|x|, |y| <= 10.5`` m (0.5 m inside the walls), so no goal
  lies outside the arena; ``low`` and ``high`` must lie in [-11, 11] m (half the arena). The
  paper's public code hid an offset of ``(0.6, 0.8)``; it is off here.
- ``render_mode``: ``None``, ``"rgb_array"`` (``render()`` returns the picture) or ``"human"``
  (``render()`` shows the same picture in a matplotlib figure, one per game, replaced at each
  call, and returns None; an interactive backend shows it in a window, a non-interactive one
  such as Agg only keeps the figure; ``close()`` closes it).
- ``observation_format``: ``"per_agent"`` (default: each role its own space), ``"shared"`` or
  ``"shared_flat"`` (one space for every agent; see Observation Space).
- ``maps``: ``True`` (default) draws the top-down maps; ``False`` leaves every ``occupancy`` all
  zeros (still in the space), for learners that read the state alone: the trainer's runs whose
  networks do not read the map (``network.map_view: none``) step faster this way.
- ``world``: ``"car"`` (default), a name registered with :func:`amtc.envs.worlds.register_world`
  (bringing one's own world: ``docs/world.md``, a complete example in 46 lines), or
  ``"point_maze"``: a ball in one of Gymnasium-Robotics' mazes
  (the ``maze`` extra), action a force in ``[-1, 1]^2``, state ``[x, y, vx, vy]`` (4,) for the
  teachers and (6,) with the goal for the student, maps of the maze's walls; its
  :class:`~amtc.envs.worlds.WorldSpec` gives the spaces (``game.world_spec``).
- ``maze``: the maze of ``world="point_maze"``: ``"UMaze"`` (default), ``"Open"``, ``"Medium"`` or
  ``"Large"``. Another world has none: it takes only the default (or None) and refuses any other.
- ``start_noise``: 0 (default: the student starts exactly where the teacher did) or ``e`` > 0 m:
  an imperfect reset, as a real robot's would be. After the restore, the student's start is moved
  to a free point drawn uniformly within ``e`` m of the teacher's start, and (for a body with a
  heading) turned by ``U(-e, e)`` rad, at rest, from the world's generator; the trial's goal and
  the teacher's reward are unchanged.

Invalid values raise ``ValueError`` naming the argument. ``env()`` wraps ``raw_env()`` in
PettingZoo's ``OrderEnforcingWrapper`` only: the out-of-bounds wrappers would turn the clipping
and ``ValueError`` contract above into assertions.

### Infos

Every agent gets the same info each turn, with the same keys and types from ``reset()`` on.
They describe the turn just played (after ``reset()``, the first turn to come):

- ``trial`` (int): index of the trial, 0 to ``N * m - 1``.
- ``phase`` (int): ``0`` (``TEACHER_PHASE``) or ``1`` (``STUDENT_PHASE``), from :mod:`amtc.envs.rules`.
- ``teacher`` (int): index of the teacher of that trial (``trial // m``).
- ``goal`` (float32 (2,)): the trial's goal; until the teacher's last step sets it, the trial's
  start position (as in the student's observation).
- ``phase_step`` (int): steps taken in that phase so far, this one included (0 after reset).
- ``trial_done`` (bool): this step ended the trial.
- ``success`` (bool): the student reached the goal (False unless ``trial_done``).
- ``distance`` (float): the student's final distance to the goal in m (0.0 unless
  ``trial_done``).

### Inspection

Read-only properties describe the current trial, for drawing and analysis: ``goal`` (``(x, y)``,
``None`` until its teacher has set it), ``start_position``, and ``teacher_path`` and
``student_path`` (tuples of ``(x, y)``, each starting at the start position); ``teachers`` lists
the teacher agents in order, and ``world`` is the :class:`~amtc.envs.world.CarWorld`. Once a
trial ends they describe the next one; after the episode's end, the last one. Whose turn comes
next and in which trial is read from the AEC API itself: ``agent_selection`` and the infos of
the turn just played. ``state_dict()`` / ``load_state_dict()`` save and restore the game
mid-episode (physics, the trial's start snapshot, the world's generator and the episode's
bookkeeping) for an exact resume.

### Version History

* v0: Initial release (amtc 0.1.0).
* v0: ``observation_format`` added (``"shared"``, ``"shared_flat"``); the default is unchanged.
* v0: ``maps`` added (``False``: no maps drawn); the default is unchanged.
* v0: ``world`` and ``maze`` added (PointMaze); ``layout``'s default is now None, meaning
  ``"random"`` as before; the car's game is unchanged.
* v0: ``start_noise`` added (imperfect resets); the default (0) is unchanged.
* v0: ``render_mode="human"`` added; a ``maze`` other than the default is refused outside
  ``point_maze`` (it was ignored).
"""

from __future__ import annotations

import copy
import logging
import math
from typing import Any

import numpy as np
from pettingzoo import AECEnv
from pettingzoo.utils import wrappers

from amtc.envs.rendering import RENDER_MODES, STUDENT_PATH, TEACHER_PATH, FrameWindow, check_render_mode
from amtc.envs.rules import (
    STUDENT_FAILURE_REWARD,
    STUDENT_PHASE,
    STUDENT_SUCCESS_REWARD,
    SUCCESS_RADIUS,
    TEACHER_FAILURE_REWARD,
    TEACHER_PHASE,
    TEACHER_SUCCESS_REWARD,
    reached,
)
from amtc.envs.shared_observations import PER_AGENT, SHARED_FLAT, SharedObservations, check_observation_format
from amtc.envs.world import resolve_layout
from amtc.envs.worlds import check_world_name, make_world, world_spec

logger = logging.getLogger(__name__)

STUDENT = "student_0"
GOAL_WALL_MARGIN = 0.5
"""How far inside the walls a goal moved by ``goal_offset`` is kept (m)."""
NOISE_TRIES = 100
"""Draws of a moved start (``start_noise``) before the exact one is kept."""


class _OrderEnforcing(wrappers.OrderEnforcingWrapper):
    """PettingZoo's order-enforcing wrapper, with :meth:`raw_env.last`'s error after the end."""

    def last(self, observe: bool = True):
        return self.env.last(observe)


def env(**kwargs: Any) -> AECEnv:
    """The game wrapped in PettingZoo's order-enforcing wrapper (the usual way to use it)."""
    return _OrderEnforcing(raw_env(**kwargs))


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _finite(name: str, value: Any) -> float:
    if isinstance(value, (bool, str, bytes)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a finite number, got {value!r}") from error
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return number


def _goal_offset(value: Any, half_extent: float) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        low, high = value
    except (TypeError, ValueError) as error:
        raise ValueError(f"goal_offset must be None or a (low, high) pair, got {value!r}") from error
    low, high = _finite("goal_offset low", low), _finite("goal_offset high", high)
    if low > high:
        raise ValueError(f"goal_offset must have low <= high, got {value!r}")
    if max(abs(low), abs(high)) > half_extent:
        raise ValueError(f"goal_offset bounds must lie in [-{half_extent:g}, {half_extent:g}] m (half the world), "
                         f"got {value!r}")
    return low, high


class raw_env(AECEnv):
    """The teacher-student game; see the module docstring for its rules."""

    metadata = {
        "name": "teacher_student_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 30,
        "is_parallelizable": False,
    }

    def __init__(
        self,
        n_teachers: int = 1,
        goals_per_teacher: int = 4,
        teacher_steps: int = 250,
        student_steps: int = 375,
        success_radius: float = SUCCESS_RADIUS,
        student_success_reward: float = STUDENT_SUCCESS_REWARD,
        student_failure_reward: float = STUDENT_FAILURE_REWARD,
        teacher_success_reward: float = TEACHER_SUCCESS_REWARD,
        teacher_failure_reward: float = TEACHER_FAILURE_REWARD,
        layout: Any = None,
        goal_offset: tuple[float, float] | None = None,
        render_mode: str | None = None,
        observation_format: str = PER_AGENT,
        maps: bool = True,
        world: str = "car",
        maze: str | None = "UMaze",
        start_noise: float = 0.0,
    ):
        super().__init__()
        self.n_teachers = _positive_int("n_teachers", n_teachers)
        self.goals_per_teacher = _positive_int("goals_per_teacher", goals_per_teacher)
        self.teacher_steps = _positive_int("teacher_steps", teacher_steps)
        self.student_steps = _positive_int("student_steps", student_steps)
        self.success_radius = _finite("success_radius", success_radius)
        if self.success_radius <= 0:
            raise ValueError(f"success_radius must be > 0, got {success_radius!r}")
        self.student_success_reward = _finite("student_success_reward", student_success_reward)
        self.student_failure_reward = _finite("student_failure_reward", student_failure_reward)
        self.teacher_success_reward = _finite("teacher_success_reward", teacher_success_reward)
        self.teacher_failure_reward = _finite("teacher_failure_reward", teacher_failure_reward)
        check_world_name(world)
        if world != "car" and layout is not None:
            raise ValueError(f"layout is the car world's; the {world} world has none (got {layout!r})")
        self.world_spec = world_spec(world, maze)
        self.goal_offset = _goal_offset(goal_offset, min(self.world_spec.half_extent))
        self.start_noise = _finite("start_noise", start_noise)
        if self.start_noise < 0:
            raise ValueError(f"start_noise must be >= 0 (m), got {start_noise!r}")
        check_render_mode(render_mode)
        self.render_mode = render_mode
        self._window = FrameWindow("teacher_student_v0")
        self.observation_format = check_observation_format(observation_format)
        layout = "random" if layout is None and world == "car" else layout
        if world == "car":
            try:
                resolve_layout(layout)
            except ValueError as error:
                raise ValueError(f"layout: {error}") from error

        self.teachers = [f"teacher_{i}" for i in range(self.n_teachers)]
        self.possible_agents = [*self.teachers, STUDENT]
        self._known_agents = frozenset(self.possible_agents)
        self._roles = {agent: index for index, agent in enumerate(self.possible_agents)}
        self._shared = None
        if self.observation_format != PER_AGENT:
            self._shared = SharedObservations(self.n_teachers, flat=self.observation_format == SHARED_FLAT,
                                              spec=self.world_spec)
        self.observation_spaces = {agent: self._space_for(agent) for agent in self.possible_agents}
        self.action_spaces = {agent: self.world_spec.action_space() for agent in self.possible_agents}
        self.agents: list[str] = []
        self.world, _ = make_world(world, layout=layout, maze=maze, maps=maps)

    # Spaces ----------------------------------------------------------------------------------

    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def _space_for(self, agent: str):
        """The agent's observation space in the chosen format."""
        if self._shared is not None:
            return self._shared.space()
        return self.world_spec.student_space() if agent == STUDENT else self.world_spec.teacher_space()

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    # Inspection: the current trial, for drawing and analysis -------------------------------

    @property
    def goal(self) -> tuple[float, float] | None:
        """The current trial's goal, ``None`` until its teacher has set it."""
        return self._goal

    @property
    def start_position(self) -> tuple[float, float]:
        return self._start_position

    @property
    def teacher_path(self) -> tuple[tuple[float, float], ...]:
        """Car positions of the current trial's teacher so far, from the start position."""
        if self._phase == TEACHER_PHASE:
            return tuple(self.world.path)
        return self._teacher_path

    @property
    def student_path(self) -> tuple[tuple[float, float], ...]:
        """Car positions of the student in the current trial, empty before it has started."""
        if self._phase == STUDENT_PHASE:
            return tuple(self.world.path)
        return ()

    # Episode ---------------------------------------------------------------------------------

    def last(self, observe: bool = True):
        """PettingZoo's ``last()``; after the episode's last dead step, a ``RuntimeError``."""
        if not self.agents:
            raise RuntimeError("every agent is done: call reset() to play again")
        return super().last(observe)

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        self.world.reset(seed=seed)
        self.agents = list(self.possible_agents)
        self.rewards = {agent: 0.0 for agent in self.agents}
        self._cumulative_rewards = {agent: 0.0 for agent in self.agents}
        self.terminations = {agent: False for agent in self.agents}
        self.truncations = {agent: False for agent in self.agents}
        self._frozen: dict[str, dict[str, np.ndarray]] = {}
        self._episode_over = False
        self._begin_trial(0)
        self._set_infos(self._turn_info())

    def _begin_trial(self, trial: int) -> None:
        """Play ``trial`` from the world's current state, which becomes its exact start."""
        self._start = self.world.snapshot()
        self._start_position = self.world.position
        self._trial = trial
        self._teacher_index = trial // self.goals_per_teacher
        self._phase = TEACHER_PHASE
        self._phase_step = 0
        self._goal: tuple[float, float] | None = None
        self._teacher_path: tuple[tuple[float, float], ...] = ()
        self.agent_selection = self.teachers[self._teacher_index]

    def step(self, action) -> None:
        if not self.agents:
            raise RuntimeError("every agent is done: call reset() to play again")
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        self.world.step(action)  # validates the action before anything changes
        self._cumulative_rewards[agent] = 0.0
        self._clear_rewards()
        self._phase_step += 1
        if self._phase == TEACHER_PHASE:
            info = self._teacher_moved(agent)
        else:
            info = self._student_moved()
        self._set_infos(info)
        self._accumulate_rewards()

    def _teacher_moved(self, teacher: str) -> dict[str, Any]:
        """After a teacher's step: on its last one, set the goal and hand the start to the student."""
        if self._phase_step < self.teacher_steps:
            return self._turn_info()
        self._frozen[teacher] = self.world_spec.teacher_observation(self.world)
        self._teacher_path = tuple(self.world.path)
        x, y = self.world.position
        if self.goal_offset is not None:
            dx, dy = self.world.rng.uniform(*self.goal_offset, size=2)
            x, y = self.world_spec.clamp_goal(x + float(dx), y + float(dy), GOAL_WALL_MARGIN)
        self._goal = (x, y)
        info = self._turn_info()
        self.world.restore(self._start)
        if self.start_noise > 0:
            self._move_start()
        self._phase = STUDENT_PHASE
        self._phase_step = 0
        self.agent_selection = STUDENT
        return info

    def _move_start(self) -> None:
        """An imperfect reset: the student's start moved to a free point drawn uniformly within
        ``start_noise`` m of the teacher's, its heading turned by U(-start_noise, start_noise) rad;
        the exact start when no such point is found in :data:`NOISE_TRIES` draws."""
        rng, (x, y) = self.world.rng, self._start_position
        for _ in range(NOISE_TRIES):
            radius, angle = self.start_noise * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
            moved = (x + radius * math.cos(angle), y + radius * math.sin(angle))
            if self.world.clearance(*moved) >= self.world.spawn_margin:
                turn = rng.uniform(-self.start_noise, self.start_noise)
                self.world.place(moved[0], moved[1], self.world.heading + float(turn))
                return

    def _student_moved(self) -> dict[str, Any]:
        """After a student's step: end the trial on success or when its steps run out."""
        success, distance = reached(self.world.position, self._goal, self.success_radius)
        if not success and self._phase_step < self.student_steps:
            return self._turn_info()
        info = self._turn_info(trial_done=True, success=success, distance=distance)
        teacher = self.teachers[self._teacher_index]
        if success:
            self.rewards[STUDENT] = self.student_success_reward
            self.rewards[teacher] = self.teacher_success_reward
        else:
            self.rewards[STUDENT] = self.student_failure_reward
            self.rewards[teacher] = self.teacher_failure_reward
        self._frozen[STUDENT] = self._student_view()
        if self._trial + 1 < self.n_teachers * self.goals_per_teacher:
            self.world.reset()
            self._begin_trial(self._trial + 1)
        else:
            self._episode_over = True
            for agent in self.agents:
                self.terminations[agent] = True
        return info

    def _turn_info(self, trial_done: bool = False, success: bool = False, distance: float = 0.0):
        goal = self._start_position if self._goal is None else self._goal
        return {
            "trial": self._trial,
            "phase": self._phase,
            "teacher": self._teacher_index,
            "goal": np.array(goal, dtype=np.float32),
            "phase_step": self._phase_step,
            "trial_done": bool(trial_done),
            "success": bool(success),
            "distance": float(distance),
        }

    def _set_infos(self, info: dict[str, Any]) -> None:
        self.infos = {agent: {**info, "goal": info["goal"].copy()} for agent in self.agents}

    # Observations and rendering --------------------------------------------------------------

    def observe(self, agent: str) -> dict[str, np.ndarray] | np.ndarray:
        if agent not in self._known_agents:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        observation = self._own_view(agent)
        if self._shared is None:
            return observation
        return self._shared(self._roles[agent], observation)

    def _own_view(self, agent: str) -> dict[str, np.ndarray]:
        """The agent's observation in its own (``"per_agent"``) shapes."""
        acting = agent == self.agent_selection and not self._episode_over
        frozen = None if acting else self._frozen.get(agent)
        if frozen is not None:
            return {key: value.copy() for key, value in frozen.items()}
        if agent == STUDENT:
            return self._student_view()
        return self.world_spec.teacher_observation(self.world)

    def _student_view(self) -> dict[str, np.ndarray]:
        """The student's view of the world now, with the current goal (the start before it is set)."""
        goal = self._start_position if self._goal is None else self._goal
        return self.world_spec.student_observation(self.world, goal, self.success_radius)

    def render(self) -> np.ndarray | None:
        """An RGB picture (480, 480, 3) of the current trial: start, goal, both paths, the car; with
        ``render_mode="human"`` that picture shown in a matplotlib window, and None."""
        if self.render_mode is None:
            logger.warning("render() called with render_mode=None; pass render_mode='rgb_array' or 'human'")
            return None
        frame = self.world.render(goal=self._goal, goal_radius=self.success_radius, start=self._start_position,
                                  paths=((self.teacher_path, TEACHER_PATH), (self.student_path, STUDENT_PATH)))
        if self.render_mode != "human":
            return frame
        self._window.show(frame)
        return None

    # Saving to disk ---------------------------------------------------------------------------

    _EPISODE_STATE = (
        "agents", "rewards", "_cumulative_rewards", "terminations", "truncations", "infos",
        "agent_selection", "_frozen", "_episode_over", "_trial", "_teacher_index", "_phase",
        "_phase_step", "_goal", "_teacher_path", "_start_position",
    )

    def state_dict(self) -> dict:
        """The game mid-episode, world and trial start included, for an exact resume."""
        return {
            "world": self.world.state_dict(snapshots=[self._start]),
            "episode": copy.deepcopy({name: getattr(self, name) for name in self._EPISODE_STATE}),
        }

    def load_state_dict(self, state: dict) -> None:
        """Continue from :meth:`state_dict` of a game built with the same arguments."""
        (self._start,) = self.world.load_state_dict(state["world"])
        for name, value in copy.deepcopy(state["episode"]).items():
            setattr(self, name, value)

    def close(self) -> None:
        """Free the physics client (and close a human window); safe to call more than once."""
        self._window.close()
        self.world.close()


__all__ = ["env", "raw_env", "STUDENT", "STUDENT_PHASE", "TEACHER_PHASE"]
