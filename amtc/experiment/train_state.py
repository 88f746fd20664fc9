"""A run's counters and running statistics: what a checkpoint holds besides the learners."""

from __future__ import annotations

import collections
import contextlib
import math
import time
from dataclasses import dataclass, field, fields

import numpy as np

from amtc.envs.rules import has_teachers
from amtc.experiment.builders import EVAL_SET_TITLES
from amtc.experiment.evaluation import EvalResult
from amtc.learning.trials import Trial

PHASES = ("collect", "store", "update", "eval", "checkpoint")
"""The parts of the training loop whose wall time a run records (``<phase>_time`` columns):
collecting a batch, cutting it into trials and storing them (relabelled copies and n-step rows
included), the gradient steps, evaluating the student, saving checkpoints."""


def end_reached(config, episodes: int, env_steps: int) -> bool:
    """Whether a run of ``config`` has reached its end after ``episodes`` episodes and ``env_steps``
    env steps: its ``episodes``, or its ``env_steps`` budget when it has one."""
    return episodes >= config.episodes or (config.env_steps is not None and env_steps >= config.env_steps)


def _mean(values) -> float | None:
    values = list(values)
    return float(np.mean(values)) if values else None




@dataclass
class TrainState:
    """Counters and running statistics of a run: what a checkpoint needs besides the learners."""

    n_teachers: int
    episodes: int = 0
    env_steps: int = 0
    teacher_steps: int = 0
    student_steps: int = 0
    gradient_steps: int = 0
    wall_time: float = 0.0
    warming_up: bool = True
    next_eval: int = 0
    next_checkpoint: int = 0
    last_success: float = float("nan")
    student_rewards: collections.deque = field(default_factory=lambda: collections.deque(maxlen=100))
    teacher_rewards: list = field(default_factory=list)
    goal_distances: collections.deque = field(default_factory=lambda: collections.deque(maxlen=100))
    losses: dict = field(default_factory=lambda: collections.defaultdict(list))
    phase_times: dict = field(default_factory=lambda: dict.fromkeys(PHASES, 0.0))
    """Seconds spent so far in each of :data:`PHASES`."""

    def __post_init__(self):
        if not self.teacher_rewards:
            self.teacher_rewards = [collections.deque(maxlen=100) for _ in range(self.n_teachers)]

    def state_dict(self) -> dict:
        """Plain containers only, so a checkpoint loads whatever module runs as ``__main__``."""
        state = {f.name: getattr(self, f.name) for f in fields(self)}
        state["losses"] = dict(self.losses)
        return state

    @classmethod
    def from_state_dict(cls, state: dict) -> TrainState:
        state = dict(state)
        state.setdefault("phase_times", dict.fromkeys(PHASES, 0.0))  # checkpoints from before the split
        restored = cls(**state)
        restored.losses = collections.defaultdict(list, state["losses"])
        return restored

    @contextlib.contextmanager
    def timing(self, phase: str):
        """Adds the wall time of the block to ``phase_times[phase]``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.phase_times[phase] += time.perf_counter() - start

    def time_split(self) -> str:
        """One line: the seconds of each phase and their share of the run's wall time."""
        total = max(self.wall_time, 1e-9)
        parts = [f"{phase} {seconds:.1f} s ({100 * seconds / total:.0f}%)"
                 for phase, seconds in self.phase_times.items()]
        rest = self.wall_time - sum(self.phase_times.values())
        return f"{self.wall_time:.1f} s: " + ", ".join(parts) + f", other {rest:.1f} s ({100 * rest / total:.0f}%)"

    def record(self, trial: Trial, curriculum: str) -> None:
        self.student_rewards.append(trial.record.student_reward)
        if has_teachers(curriculum):
            self.teacher_rewards[trial.record.teacher_index].append(trial.record.teacher_reward)
        self.goal_distances.append(trial.record.goal_distance)

    def metrics_row(self, results: dict[str, EvalResult]) -> dict:
        """The metrics row of an evaluation; ``results`` by set (``make_eval_sets``), a set it
        lacks leaving its cells empty."""
        train_result = results["train"]
        row = {
            "episode": self.episodes, "env_steps": self.env_steps,
            "teacher_env_steps": self.teacher_steps, "student_env_steps": self.student_steps,
            "gradient_steps": self.gradient_steps, "wall_time": round(self.wall_time, 3),
            "steps_to_goal": None if math.isnan(train_result.steps_to_goal) else train_result.steps_to_goal,
            "student_reward_last100": _mean(self.student_rewards),
            "teacher_reward_last100": _mean(v for q in self.teacher_rewards for v in q),
            "goal_distance": _mean(self.goal_distances),
            "loss_student_actor": _mean(self.losses["student_loss_actor"]),
            "loss_student_critic": _mean(self.losses["student_loss_qvalue"]),
            "loss_bc": _mean(self.losses["student_loss_bc"]),
            "loss_teacher_actor": _mean(self.losses["teacher_loss_actor"]),
            "loss_teacher_critic": _mean(self.losses["teacher_loss_qvalue"]),
            **{f"{phase}_time": round(seconds, 3) for phase, seconds in self.phase_times.items()},
        }
        for name in EVAL_SET_TITLES:
            prefix = "" if name == "train" else f"{name}_"
            result = results.get(name)
            row[f"{prefix}success_rate"] = None if result is None else result.success_rate
            row[f"{prefix}final_distance"] = None if result is None else result.final_distance
        for k, rewards in enumerate(self.teacher_rewards):
            row[f"teacher_{k}_reward_last100"] = _mean(rewards)
        return row
