"""The config's sections: nested frozen dataclasses, each field with its default, its type, its
range check and its one-line description (the string under it, which ``--help`` shows).

Why typed: a run is defined by its config alone (it is saved with the run and read back on
resume), so every value is type-checked and range-checked when a config is built, and a wrong
key or value fails at once with an error naming the dotted key, not hours into training. The
defaults are the paper's hyper-parameters (1 teacher x 4 goals, TD3 batch 512, replay 5000,
250/375 steps, ~10k episodes), except ``network.preset``, which defaults to the CPU-friendly
``light`` encoder. Reading presets, overrides and run folders' configs is
:mod:`amtc.runs.config`'s.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import textwrap
import types
import typing
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from amtc.envs.mazes import MAZES
from amtc.envs.rules import (
    CURRICULA,
    NO_CURRICULUM,
    RANDOM_TEACHERS,
    STUDENT_FAILURE_REWARD,
    STUDENT_SUCCESS_REWARD,
    SUCCESS_RADIUS,
    TEACHER_FAILURE_REWARD,
    TEACHER_SUCCESS_REWARD,
    return_range,
)
from amtc.envs.worlds import has_heading, unknown_world_error, world_names

if TYPE_CHECKING:
    pass

CONFIG_VERSION = 1
"""Schema version this code reads and writes; bump it when keys change meaning."""

LAYOUTS = ("random", "empty", "racetrack")
DEVICES = ("auto", "cpu", "cuda")
NETWORK_PRESETS = ("light", "paper")
MAP_VIEWS = ("full", "crop", "none")
BC_TARGETS = ("policy", "trace")


class ConfigError(ValueError):
    """A config key or value is wrong; the message names the dotted key or the file."""


def type_name(value: Any) -> str:
    return type(value).__name__


def coerce(value: Any, hint: Any, key: str) -> Any:
    """Check ``value`` against a field's type hint; return it normalised (int->float, list->tuple)."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return coerce(value, inner, key)
    if origin is tuple:
        elem = typing.get_args(hint)[0]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list, got {value!r} ({type_name(value)})")
        return tuple(coerce(v, elem, f"{key}[{i}]") for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {value!r} ({type_name(value)})")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} must be an integer, got {value!r} ({type_name(value)})")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} must be a number, got {value!r} ({type_name(value)})")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r} ({type_name(value)})")
        return value
    raise TypeError(f"unsupported config field type {hint!r} for {key}")


class _Section:
    """Base of the config sections: type-checks every field, then runs the section's checks."""

    SECTION: ClassVar[str] = ""

    def _key(self, name: str) -> str:
        return f"{self.SECTION}.{name}" if self.SECTION else name

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            if dataclasses.is_dataclass(hints[f.name]):
                continue
            value = coerce(getattr(self, f.name), hints[f.name], self._key(f.name))
            object.__setattr__(self, f.name, value)
        self._validate()

    def _validate(self) -> None:
        """Range checks of the section; raise ``ConfigError`` naming the dotted key."""

    def _require(self, name: str, ok: bool, what: str) -> None:
        if not ok:
            raise ConfigError(f"{self._key(name)} must be {what}, got {getattr(self, name)!r}")

    def _positive(self, *names: str) -> None:
        for name in names:
            self._require(name, getattr(self, name) > 0, "positive")

    def _non_negative(self, *names: str) -> None:
        for name in names:
            self._require(name, getattr(self, name) >= 0, ">= 0")

    def _choice(self, name: str, choices: Sequence[str]) -> None:
        self._require(name, getattr(self, name) in choices, f"one of {', '.join(choices)}")


@dataclass(frozen=True)
class GameConfig(_Section):
    """The adversarial game. Every curriculum plays ``n_teachers * goals_per_teacher`` goals an
    episode: ``teachers`` (the method), ``none`` (the student alone on random free-space goals,
    within reach with ``goal_distance``) and ``random`` (teachers act uniformly at random and never
    learn)."""

    SECTION: ClassVar[str] = "game"

    n_teachers: int = 1
    """Number of teachers N."""
    goals_per_teacher: int = 4
    """Goals m each teacher sets per episode (an episode is N * m trials)."""
    teacher_steps: int = 250
    """Steps a teacher drives to set its goal."""
    student_steps: int = 375
    """The most steps the student gets to reach a goal."""
    success_radius: float = SUCCESS_RADIUS
    """Distance to the goal (m) that counts as reaching it."""
    student_success_reward: float = STUDENT_SUCCESS_REWARD
    """The student's reward when it reaches the goal."""
    student_failure_reward: float = STUDENT_FAILURE_REWARD
    """The student's reward when it misses."""
    teacher_success_reward: float = TEACHER_SUCCESS_REWARD
    """The goal-setting teacher's reward when the student reaches its goal."""
    teacher_failure_reward: float = TEACHER_FAILURE_REWARD
    """The goal-setting teacher's reward when the student misses."""
    layout: str = "random"
    """Training obstacles: random (new boxes every trial), empty or racetrack (the held-out layout)."""
    n_boxes: int = 5
    """Boxes of the random layout."""
    box_gap: float = 1.5
    """Least gap (m) between the random layout's boxes and from the walls."""
    goal_offset: tuple[float, ...] | None = None
    """null, or [low, high]: add U(low, high) m to each axis of a teacher's goal."""
    curriculum: str = "teachers"
    """teachers (the method), random (random teachers that never learn) or none (the student alone)."""
    goal_distance: tuple[float, ...] | None = None
    """null, or [low, high] (m), with curriculum none only: the student's random goals that far away and reachable."""
    world: str = "car"
    """The world: car (PyBullet, the paper's) or point_maze (Gymnasium-Robotics' PointMaze, the maze extra)."""
    maze: str = "UMaze"
    """The maze of point_maze: UMaze, Open, Medium or Large."""
    start_noise: float = 0.0
    """Imperfect resets: the student's start moved up to this far (m) from the teacher's, turned up to this (rad)."""

    @property
    def goals_per_episode(self) -> int:
        return self.n_teachers * self.goals_per_teacher

    def _validate(self) -> None:
        self._positive("n_teachers", "goals_per_teacher", "teacher_steps", "student_steps")
        self._positive("success_radius")
        for name in (
            "student_success_reward",
            "student_failure_reward",
            "teacher_success_reward",
            "teacher_failure_reward",
        ):
            self._require(name, math.isfinite(getattr(self, name)), "finite")
        self._choice("layout", LAYOUTS)
        self._non_negative("n_boxes", "box_gap")
        self._choice("curriculum", CURRICULA)
        if self.world not in world_names():
            raise ConfigError(f"game.{unknown_world_error(self.world)}")
        self._require("start_noise", math.isfinite(self.start_noise) and self.start_noise >= 0,
                      "a finite distance >= 0")
        self._choice("maze", tuple(MAZES))
        if self.world != "point_maze" and self.maze != GameConfig.maze:
            raise ConfigError(f"game.maze ({self.maze}) is the point_maze world's; the {self.world} world has no maze")
        if self.curriculum == NO_CURRICULUM and self.start_noise != 0:
            raise ConfigError(f"game.start_noise ({self.start_noise}) must be 0 when game.curriculum is none: it "
                              f"moves the student's start off the teacher's, and there is no teacher")
        if self.goal_offset is not None:
            low, high = self._pair("goal_offset")
            self._require("goal_offset", low <= high, "[low, high] with low <= high")
        if self.goal_distance is not None:
            self._require("goal_distance", self.curriculum == NO_CURRICULUM,
                          "null unless curriculum is none (teachers set the goals otherwise)")
            low, high = self._pair("goal_distance")
            self._require("goal_distance", self.success_radius < low < high,
                          "[low, high] with success_radius < low < high")
        if self.layout == "racetrack":
            warnings.warn(
                "game.layout is racetrack, the held-out evaluation layout: training on it "
                "leaks the test set",
                UserWarning,
                stacklevel=2,
            )

    def _pair(self, name: str) -> tuple[float, float]:
        """The [low, high] key ``name``, checked to be two finite numbers."""
        value = getattr(self, name)
        self._require(name, len(value) == 2 and all(math.isfinite(v) for v in value),
                      "null or [low, high] of finite numbers")
        return value[0], value[1]


@dataclass(frozen=True)
class CollectorConfig(_Section):
    """Rollout collection. ``num_envs`` games are stepped in lock-step (one batched network call
    per step). The first ``warmup_episodes`` episodes, counted over all games, use uniform random
    actions for every agent and count toward ``episodes``; the default, one lock-step round of
    8 games, gives each teacher of every paper run more than a 512-transition batch. An agent is
    not updated while its buffer holds fewer than ``td3.batch_size`` transitions.
    ``processes`` splits the games over that many processes (this one and ``processes - 1``
    children, :mod:`amtc.rollout.shards`), so their physics runs on several cores; the results are
    the same for any value. Worth it with many games and a core to spare
    (``benchmarks/speed/collection_speed.py``)."""

    SECTION: ClassVar[str] = "collector"

    num_envs: int = 8
    """Games stepped in lock-step, one batched network call per step."""
    warmup_episodes: int = 8
    """Episodes (over all games) of uniform random actions before the policies act."""
    processes: int = 1
    """Processes the games are split over (results are the same for any value)."""

    def _validate(self) -> None:
        self._positive("num_envs", "processes")
        self._non_negative("warmup_episodes")
        self._require("processes", self.processes <= self.num_envs,
                      f"at most collector.num_envs ({self.num_envs})")


@dataclass(frozen=True)
class TD3Config(_Section):
    """TD3, shared by teachers and student. ``gradient_steps`` is the number of gradient steps of
    each update of Algorithm 1; the same for every teacher count, so the student gets
    ``goals_per_episode * gradient_steps`` steps an episode in every run.
    ``exploration_correlation`` (rho in [0, 1)): 0 is the paper's i.i.d. Gaussian exploration;
    above 0 the noise is an Ornstein-Uhlenbeck process with that correlation per step and std
    ``exploration_sigma`` (``amtc.learning.td3.TD3Hyperparameters`` says more)."""

    SECTION: ClassVar[str] = "td3"

    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Target networks' soft-update rate."""
    lr: float = 3e-4
    """Adam learning rate of actors and critics."""
    policy_noise: float = 0.1
    """Std of the target policy's smoothing noise."""
    noise_clip: float = 0.2
    """Clip of the target policy's smoothing noise."""
    policy_delay: int = 2
    """Critic steps per actor step."""
    exploration_sigma: float = 0.1
    """Std of the exploration noise."""
    exploration_correlation: float = 0.0
    """0: i.i.d. Gaussian exploration; in (0, 1): Ornstein-Uhlenbeck noise with this correlation per step."""
    batch_size: int = 512
    """Transitions per gradient step."""
    buffer_size: int = 5000
    """Transitions each replay buffer holds."""
    gradient_steps: int = 1
    """Gradient steps of each update of Algorithm 1 (one teacher and one student update per trial)."""
    student_gradient_steps: int | None = None
    """null, or the student's gradient steps per update (the teachers keep gradient_steps)."""
    clip_targets: bool = False
    """clip each critic's TD target to the returns its sparse rewards allow (Config.target_ranges)."""
    student_n_step: int = 1
    """1 (TD(0)), or n: the student learns from n-step returns of its attempts and their copies
    (amtc.learning.n_step)."""

    def _validate(self) -> None:
        self._require("gamma", 0 < self.gamma <= 1, "in (0, 1]")
        self._require("tau", 0 < self.tau <= 1, "in (0, 1]")
        self._require("lr", 0 < self.lr < math.inf, "positive and finite")
        for name in ("policy_noise", "noise_clip", "exploration_sigma"):
            self._require(name, 0 <= getattr(self, name) < math.inf, ">= 0 and finite")
        self._require("exploration_correlation", 0 <= self.exploration_correlation < 1, "in [0, 1)")
        self._positive("policy_delay", "batch_size", "buffer_size", "gradient_steps", "student_n_step")
        self._require("student_gradient_steps", self.student_gradient_steps is None or self.student_gradient_steps > 0,
                      "null or a positive integer")
        if self.buffer_size < self.batch_size:
            raise ConfigError(
                f"td3.buffer_size ({self.buffer_size}) must be >= td3.batch_size ({self.batch_size})"
            )


@dataclass(frozen=True)
class NetworkSection(_Section):
    """Actor/critic architecture: a named preset (``light`` for CPUs, ``paper`` for the paper's
    CNN), each key that is not null replacing that part of the preset. ``map_pool`` max-pools the
    map before the convolutions; ``car_frame`` adds the velocity and goal in the car's frame to
    the state input, ``goal_bearing`` the goal's bearing (:mod:`amtc.learning.networks` documents
    all three)."""

    SECTION: ClassVar[str] = "network"

    OVERRIDES: ClassVar[tuple[str, ...]] = ("conv_channels", "kernels", "strides", "head", "map_pool", "car_frame",
                                            "goal_bearing", "map_view", "crop", "egocentric")
    """The keys that replace the part of :class:`amtc.learning.networks.NetworkSpec` of the same name."""

    preset: str = "light"
    """light (16-32 channels, 128-128 head; the CPU default) or paper (32-64-64, 256-256)."""
    conv_channels: tuple[int, ...] | None = None
    """null, or the output channels of each conv layer."""
    kernels: tuple[int, ...] | None = None
    """null, or the kernel size of each conv layer."""
    strides: tuple[int, ...] | None = None
    """null, or the stride of each conv layer."""
    head: tuple[int, ...] | None = None
    """null, or the hidden sizes of the MLP head."""
    map_pool: int | None = None
    """null, or max-pool the map by this factor before the convolutions."""
    car_frame: bool | None = None
    """null, or also feed the velocity and the goal in the car's own frame."""
    goal_bearing: bool | None = None
    """null, or also feed the student the goal's bearing from the car's heading."""
    map_view: str | None = None
    """null, or what the convolutions see: full (the map), crop (a window around the car) or none."""
    crop: int | None = None
    """null, or the side (odd, pixels) of the crop window around the car."""
    egocentric: bool | None = None
    """null, or the student's state input keeps only roll, pitch and the car-frame features."""

    def _validate(self) -> None:
        self._choice("preset", NETWORK_PRESETS)
        self._require("map_pool", self.map_pool is None or self.map_pool > 0, "null or a positive integer")
        self._require("map_view", self.map_view is None or self.map_view in MAP_VIEWS,
                      f"null or one of {', '.join(MAP_VIEWS)}")
        self._require("crop", self.crop is None or (self.crop > 0 and self.crop % 2 == 1),
                      "null or an odd positive integer")
        if self.egocentric and self.car_frame is not True:
            raise ConfigError(f"network.egocentric needs network.car_frame: true (the car-frame features are what it "
                              f"keeps of the state), got network.car_frame: {self.car_frame}")
        for name in ("conv_channels", "kernels", "strides", "head"):
            value = getattr(self, name)
            ok = value is None or (len(value) > 0 and all(v > 0 for v in value))
            self._require(name, ok, "null or a non-empty list of positive integers")
        conv_lists = ("conv_channels", "kernels", "strides")
        conv = {n: len(getattr(self, n)) for n in conv_lists if getattr(self, n) is not None}
        if len(set(conv.values())) > 1:
            lengths = ", ".join(f"network.{n} has {k}" for n, k in conv.items())
            raise ConfigError(f"network conv lists must have one entry per layer: {lengths}")


@dataclass(frozen=True)
class BCConfig(_Section):
    """Behaviour cloning in the student's actor loss: ``weight`` is beta (0 disables); ``target``
    is ``policy`` (the teacher's current actor on the student's states) or ``trace`` (the
    teacher's recorded actions, goal-relabelled)."""

    SECTION: ClassVar[str] = "bc"

    weight: float = 1.0
    """Weight beta of the BC term in the student's actor loss (0: no BC)."""
    target: str = "policy"
    """policy (the teacher's current actor on the student's states) or trace (its recorded actions)."""

    def _validate(self) -> None:
        self._require("weight", 0 <= self.weight < math.inf, ">= 0 and finite")
        self._choice("target", BC_TARGETS)


@dataclass(frozen=True)
class HERConfig(_Section):
    """Hindsight relabelling of the student's own attempts (:mod:`amtc.learning.hindsight`): every
    student transition is also stored ``goals`` more times, each with a goal the car reached later
    in the same attempt and the game's reward for it; with ``traces`` the teacher's drive of each
    trial is stored as a student attempt too. Off in the paper's presets."""

    SECTION: ClassVar[str] = "her"

    goals: int = 0
    """Relabelled copies of each student transition (future strategy); 0: no relabelling."""
    traces: bool = False
    """Also store each teacher's drive as student transitions towards the goal it set (and their relabelled copies)."""

    def _validate(self) -> None:
        self._non_negative("goals")


@dataclass(frozen=True)
class EvalConfig(_Section):
    """Evaluation of the student without exploration noise, every ``every_episodes`` episodes, on
    a goal set drawn once from ``seed`` (the same for every run, so runs are comparable).

    Held-out goals lie at least 2 m from their start; ``max_goal_distance`` (metres, null: no
    bound) keeps them within reach of short attempts (``max_steps``). The test sets are drawn
    the same way from ``test_seed``: settings have been chosen on the held-out goals, so the
    test goals, which nothing chooses by, give the unbiased figure."""

    SECTION: ClassVar[str] = "eval"

    every_episodes: int = 10
    """Episodes between evaluations (one metrics row each)."""
    train_goals: int = 100
    """Held-out goals on the training layout distribution."""
    racetrack_goals: int = 50
    """Goals on the racetrack layout (0: none)."""
    seed: int = 12345
    """Seed of the held-out goals (the same for every run that shares it)."""
    max_steps: int = 375
    """Steps the student gets per held-out attempt."""
    max_goal_distance: float | None = None
    """null, or the farthest (m) a held-out goal lies from its start (the nearest is 2 m)."""
    test_goals: int = 50
    """Test goals, drawn like the held-out ones from test_seed; reported, never used to choose (0: none)."""
    test_racetrack_goals: int = 20
    """Test goals on the racetrack, drawn from test_seed + 1 (0: none)."""
    test_seed: int = 67890
    """Seed of the test goals (more than 1 away from seed, so no set repeats another's draws)."""
    hard_goals: int = 0
    """Goals of a harder set, evaluated once when the run ends (0: none): drawn like the held-out
    ones from hard_seed, but hard_min_distance to hard_max_distance away, hard_max_steps steps each."""
    hard_seed: int = 13579
    """Seed of the harder set (other than seed, seed + 1, test_seed and test_seed + 1)."""
    hard_min_distance: float = 5.0
    """The nearest a goal of the harder set lies from its start (m)."""
    hard_max_distance: float = 8.0
    """The farthest a goal of the harder set lies from its start (m)."""
    hard_max_steps: int = 150
    """Steps the student gets per attempt of the harder set."""

    def _validate(self) -> None:
        self._positive("every_episodes", "max_steps")
        if self.max_goal_distance is not None:
            self._require("max_goal_distance", math.isfinite(self.max_goal_distance) and self.max_goal_distance > 2.0,
                          "null or a finite distance above 2.0 m (held-out goals are at least 2 m away)")
        self._non_negative("train_goals", "racetrack_goals", "seed", "test_goals", "test_racetrack_goals", "test_seed",
                           "hard_goals", "hard_seed")
        self._positive("hard_max_steps")
        self._require("hard_min_distance", math.isfinite(self.hard_min_distance) and self.hard_min_distance >= 2.0,
                      "a finite distance of at least 2.0 m")
        self._require("hard_max_distance", math.isfinite(self.hard_max_distance)
                      and self.hard_max_distance > self.hard_min_distance, "finite and above hard_min_distance")
        if self.hard_goals and self.hard_seed in {self.seed, self.seed + 1, self.test_seed, self.test_seed + 1}:
            raise ConfigError(f"eval.hard_seed ({self.hard_seed}) must differ from the seeds of the held-out and "
                              f"test sets (eval.seed, eval.seed + 1, eval.test_seed, eval.test_seed + 1)")
        if (self.test_goals or self.test_racetrack_goals) and abs(self.test_seed - self.seed) <= 1:
            raise ConfigError(
                f"eval.test_seed ({self.test_seed}) must differ from eval.seed ({self.seed}) by more than 1: "
                f"the held-out sets are drawn from eval.seed and eval.seed + 1, the test sets from "
                f"eval.test_seed and eval.test_seed + 1, and a test set must not repeat a held-out one"
            )


@dataclass(frozen=True)
class LogConfig(_Section):
    """Logging and checkpoints."""

    SECTION: ClassVar[str] = "log"

    tensorboard: bool = True
    """Write TensorBoard logs to the run folder."""
    checkpoint_every_episodes: int = 10
    """Episodes between checkpoints (the newest two are kept)."""
    progress_bar: bool = True
    """Show a progress bar."""

    def _validate(self) -> None:
        self._positive("checkpoint_every_episodes")


@dataclass(frozen=True)
class Config(_Section):
    """A whole run. Training stops after ``episodes`` episodes or, when ``env_steps`` is set,
    once that many environment steps (teachers' and student's together) were taken, whichever
    comes first; the episode in progress is finished."""

    version: int = CONFIG_VERSION
    """Schema version of the config."""
    seed: int = 0
    """Seed of everything random in the run."""
    device: str = "auto"
    """auto (cuda when available), cpu or cuda."""
    threads: int = 1
    """torch intra-op threads; 1 keeps torch from contending with the physics on a small CPU."""
    episodes: int = 10_000
    """Episodes to train."""
    env_steps: int | None = None
    """null, or stop once this many env steps (teachers' and student's) were taken."""
    imports: tuple[str, ...] = ()
    """Modules (names, or .py files) imported before the config is read, where worlds of one's own register."""
    game: GameConfig = field(default_factory=GameConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    td3: TD3Config = field(default_factory=TD3Config)
    network: NetworkSection = field(default_factory=NetworkSection)
    bc: BCConfig = field(default_factory=BCConfig)
    her: HERConfig = field(default_factory=HERConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    log: LogConfig = field(default_factory=LogConfig)

    def _validate(self) -> None:
        check_version(self.version)
        self._require("seed", 0 <= self.seed < 2**63, "an integer in [0, 2**63)")
        self._choice("device", DEVICES)
        self._positive("threads", "episodes")
        if self.env_steps is not None:
            self._positive("env_steps")
        hints = typing.get_type_hints(type(self))
        for name in SECTIONS:
            if not isinstance(getattr(self, name), hints[name]):
                raise ConfigError(f"{name} must be a {hints[name].__name__}, got {getattr(self, name)!r}")
        if self.game.curriculum == RANDOM_TEACHERS and self.bc.weight != 0 and self.bc.target == "policy":
            raise ConfigError(
                "bc.target must be trace when game.curriculum is random (random teachers have no "
                "actor to query; their recorded traces are what the student clones)"
            )
        ranges = self.target_ranges().values()
        if self.td3.clip_targets and not all(math.isfinite(low) and math.isfinite(high) for low, high in ranges):
            raise ConfigError(
                f"td3.clip_targets needs td3.gamma < 1 when game.student_failure_reward is not 0 (got "
                f"{self.game.student_failure_reward}): the student's hindsight copies earn it on every "
                f"step, so undiscounted returns have no bound to clip to"
            )
        conflicts = self.car_only_settings()
        if conflicts:
            wrong = ", ".join(f"{key}={value}" for key, (value, _) in conflicts.items())
            fix = " ".join(f"{key}={fixed}" for key, (_, fixed) in conflicts.items())
            raise ConfigError(f"game.world is {self.game.world}, and {wrong} {'is' if len(conflicts) == 1 else 'are'} "
                              f"the car world's (its obstacle layouts, its held-out racetrack, a body with a heading): "
                              f"set {fix}, or start from --config world-template")
        if self.game.curriculum == NO_CURRICULUM and self.her.traces:
            raise ConfigError("her.traces must be false when game.curriculum is none (no teacher drives)")
        if self.game.curriculum == NO_CURRICULUM and self.bc.weight != 0:
            raise ConfigError(
                f"bc.weight must be 0 when game.curriculum is none (there is no teacher to clone), "
                f"got {self.bc.weight}"
            )

    def car_only_settings(self) -> dict[str, tuple[Any, Any]]:
        """The settings of this config that only the car world has, set although the world is
        another: ``{key: (value, what to set instead)}``. The car's layout keys at their defaults
        stand for "the world's own" in every world; the body-frame features need a heading."""
        world, game, conflicts = self.game.world, self.game, {}
        if world != "car":
            defaults = GameConfig()
            for key in ("layout", "n_boxes", "box_gap"):
                if getattr(game, key) != getattr(defaults, key):
                    conflicts[f"game.{key}"] = (getattr(game, key), getattr(defaults, key))
            for key in ("racetrack_goals", "test_racetrack_goals"):
                if getattr(self.eval, key):
                    conflicts[f"eval.{key}"] = (getattr(self.eval, key), 0)
        if not has_heading(world, game.maze):
            for key in ("car_frame", "goal_bearing", "egocentric"):
                if getattr(self.network, key):
                    conflicts[f"network.{key}"] = ("true", "false")
        return conflicts

    def target_ranges(self) -> dict[str, tuple[float, float]]:
        """The returns each role's sparse rewards allow (:func:`amtc.envs.rules.return_range`),
        which ``td3.clip_targets`` clips its critic's targets to: a teacher's one reward at the end;
        the student's at the end, or on every step of a hindsight copy that misses its goal."""
        game, gamma = self.game, self.td3.gamma
        return {
            "teacher": return_range((game.teacher_success_reward, game.teacher_failure_reward), gamma=gamma),
            "student": return_range((game.student_success_reward, game.student_failure_reward),
                                    every_step=(game.student_failure_reward,), gamma=gamma),
        }


SECTIONS = ("game", "collector", "td3", "network", "bc", "her", "eval", "log")


def _attribute_docs(cls: type) -> dict[str, str]:
    """The first line of each field's attribute docstring (the string under the field)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, following in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(following, ast.Expr) and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)):
            docs[node.target.id] = following.value.value.strip().splitlines()[0]
    return docs


def key_descriptions() -> dict[str, str]:
    """Every config key (dotted) with its one-line description, in schema order."""
    descriptions = {}
    top = _attribute_docs(Config)
    for name in field_names(Config):
        if name in SECTIONS:
            section = _attribute_docs(section_class(name))
            for key in field_names(section_class(name)):
                descriptions[f"{name}.{key}"] = section.get(key, "")
        else:
            descriptions[name] = top.get(name, "")
    return descriptions


def check_version(version: Any) -> None:
    if version != CONFIG_VERSION:
        raise ConfigError(
            f"config version {version!r} is not supported: this amtc reads config version {CONFIG_VERSION}"
        )


def field_names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def section_class(name: str) -> type:
    return typing.get_type_hints(Config)[name]


