"""A run's counters and running statistics: what a checkpoint holds besides the learners."""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field, fields

import numpy as np

from amtc.envs.rules import has_teachers
from amtc.experiment.evaluation import EvalResult
from amtc.learning.trials import Trial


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

    def __post_init__(self):
        if not self.teacher_rewards:
            self.teacher_rewards = [collections.deque(maxlen=100) for _ in range(self.n_teachers)]

    def state_dict(self) -> dict:
        """Plain containers only, so a checkpoint loads whatever module runs as ``__main__``."""
        state = {f.name: getattr(self, f.name) for f in fields(self)}
        state["losses"] = dict(self.losses)
        return state

    @classmethod
    def from_state_dict(cls, state: dict) -> "TrainState":
        restored = cls(**state)
        restored.losses = collections.defaultdict(list, state["losses"])
        return restored

    def record(self, trial: Trial, curriculum: str) -> None:
        self.student_rewards.append(trial.record.student_reward)
        if has_teachers(curriculum):
            self.teacher_rewards[trial.record.teacher_index].append(trial.record.teacher_reward)
        self.goal_distances.append(trial.record.goal_distance)

    def metrics_row(self, results: dict[str, EvalResult]) -> dict:
        train_result, track = results["train"], results.get("racetrack")
        row = {
            "episode": self.episodes, "env_steps": self.env_steps,
            "teacher_env_steps": self.teacher_steps, "student_env_steps": self.student_steps,
            "gradient_steps": self.gradient_steps, "wall_time": round(self.wall_time, 3),
            "success_rate": train_result.success_rate,
            "racetrack_success_rate": track.success_rate if track else None,
            "final_distance": train_result.final_distance,
            "racetrack_final_distance": track.final_distance if track else None,
            "steps_to_goal": None if math.isnan(train_result.steps_to_goal) else train_result.steps_to_goal,
            "student_reward_last100": _mean(self.student_rewards),
            "teacher_reward_last100": _mean(v for q in self.teacher_rewards for v in q),
            "goal_distance": _mean(self.goal_distances),
            "loss_student_actor": _mean(self.losses["student_loss_actor"]),
            "loss_student_critic": _mean(self.losses["student_loss_qvalue"]),
            "loss_bc": _mean(self.losses["student_loss_bc"]),
            "loss_teacher_actor": _mean(self.losses["teacher_loss_actor"]),
            "loss_teacher_critic": _mean(self.losses["teacher_loss_qvalue"]),
        }
        for k, rewards in enumerate(self.teacher_rewards):
            row[f"teacher_{k}_reward_last100"] = _mean(rewards)
        return row
