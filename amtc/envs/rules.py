"""The rules every part of amtc shares, defined once: what success is, the game's phases, the
kinds of curriculum a run can play, and the returns its sparse rewards allow.

Success: the student reaches a goal when, after one of its steps, the car's position (its base,
see :class:`amtc.envs.world.CarWorld`) lies within ``success_radius`` of the goal, boundary
included. The attempt ends on that step. The teacher-student game, the GoalReaching env and
evaluation all decide it with :func:`reached`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

TEACHER_PHASE = 0
"""A trial's first phase: the acting teacher drives to set the goal."""

STUDENT_PHASE = 1
"""A trial's second phase: the student, restored to the trial's start, drives to the goal."""

TEACHERS = "teachers"
"""The method: learning teachers set the goals."""

RANDOM_TEACHERS = "random"
"""Teachers act uniformly at random and never learn; the student still clones their traces."""

NO_CURRICULUM = "none"
"""No teachers: the student alone on random free-space goals (:mod:`amtc.envs.goal_reaching`)."""

CURRICULA = (TEACHERS, NO_CURRICULUM, RANDOM_TEACHERS)

SUCCESS_RADIUS = 1.0
"""The default success radius (m): the game's, the student alone's and a run's ``game.success_radius``."""
STUDENT_SUCCESS_REWARD = 5.0
"""The paper's sparse rewards, the defaults of the game, the student alone and a run's ``game`` section:
the student's on reaching the goal, ..."""
STUDENT_FAILURE_REWARD = 0.0
"""... the student's on every other step, ..."""
TEACHER_SUCCESS_REWARD = -5.0
"""... the teacher's when the student reaches its goal (adversarial), ..."""
TEACHER_FAILURE_REWARD = 5.0
"""... and the teacher's when the student misses it."""


def distance_to_goal(position: Sequence[float], goal: Sequence[float]) -> float:
    """Straight-line distance (m) from ``position`` (x, y, ...) to ``goal`` (x, y)."""
    return math.hypot(float(position[0]) - float(goal[0]), float(position[1]) - float(goal[1]))


def reached(position: Sequence[float], goal: Sequence[float], success_radius: float) -> tuple[bool, float]:
    """(success, distance): whether ``position`` is within ``success_radius`` of ``goal``."""
    distance = distance_to_goal(position, goal)
    return distance <= success_radius, distance


def reached_all(positions: np.ndarray, goals: np.ndarray, success_radius: float) -> np.ndarray:
    """:func:`reached`'s success for many (position, goal) pairs at once: arrays [..., >= 2]
    (x, y first) that broadcast, to a bool array of their broadcast shape.

    NumPy's hypot may differ from ``math.hypot`` in the last bit, so pairs whose distance lies
    within 1e-9 m of the radius are decided by :func:`reached` itself: the result is the same
    as calling it pair by pair, at a small fraction of the cost.
    """
    positions, goals = np.asarray(positions, dtype=np.float64), np.asarray(goals, dtype=np.float64)
    distance = np.hypot(positions[..., 0] - goals[..., 0], positions[..., 1] - goals[..., 1])
    success = distance <= success_radius
    close = np.abs(distance - success_radius) <= 1e-9
    if close.any():
        positions, goals = np.broadcast_to(positions, (*success.shape, positions.shape[-1])), \
            np.broadcast_to(goals, (*success.shape, goals.shape[-1]))
        for at in zip(*np.nonzero(close)):
            success[at] = reached(positions[at], goals[at], success_radius)[0]
    return success


def has_teachers(curriculum: str) -> bool:
    """Whether the games have teachers (learning or random) that set goals and leave traces."""
    return curriculum != NO_CURRICULUM


def teachers_learn(curriculum: str) -> bool:
    """Whether the teachers are learning agents with networks, buffers and updates."""
    return curriculum == TEACHERS


def return_range(final: Sequence[float], every_step: Sequence[float] = (), gamma: float = 0.99) -> tuple[float, float]:
    """Bounds of the discounted return of an agent rewarded with one of ``final`` at a trial's end
    and with one of ``every_step`` (possibly) on every step, 0 otherwise.

    A reward r once gives gamma^k r, between 0 and r; one on every step at most r / (1 - gamma).
    The teachers get one reward at the end; the student too, but its hindsight copies give the
    failure reward on every step that misses their goal.
    """
    horizon = math.inf if gamma >= 1 else 1.0 / (1.0 - gamma)
    values = [0.0, *final, *(r * horizon for r in every_step if r != 0)]
    return min(values), max(values)
