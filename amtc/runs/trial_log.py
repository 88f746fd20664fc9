"""A run's per-trial log, ``trials.csv``: where each teacher set each goal, and whether the
student reached it.

Why: the metrics rows average the last 100 trials; what the teachers learn (where they put their
goals, how far away, how often the student gets there) needs every trial, so that any run can be
drawn later (``benchmarks/study/plot_teachers.py``).

A trial's row is written when its episode ends, so ``episode`` is that episode's number in the
run's count (the ``episode`` of ``metrics.csv``: episodes finished, the first being 1; episodes
that end in one batch are numbered in game order). The rows of the episodes still in progress are
held here and saved in every checkpoint, so the rows after a checkpoint's episode are exactly the
ones written after it: a resumed run drops them (``truncate_after``), as it drops the metrics
rows, and writes them again. A run that ends leaves its unfinished episodes out.

Columns (:data:`amtc.runs.run_dir.TRIAL_COLUMNS`):

- ``episode``; ``env_steps``: the run's env steps (teachers' and student's) at the end of the
  batch in which the episode ended;
- ``teacher``: the teacher who set the goal (0 in runs without teachers); ``trial``: the trial's
  index in its episode;
- ``goal_x``, ``goal_y``: the goal in the frame of the student's start pose (x ahead of the car,
  y to its left, m); ``goal_distance``: its distance from the start (m);
- ``success``: 1 if the student reached the goal, else 0; ``final_distance``: the student's
  distance to the goal when its attempt ended (m); ``student_steps``: the steps it took;
- ``student_reward``, ``teacher_reward``: the trial's sparse rewards (the teacher's is 0 in runs
  without teachers);
- ``goal_blocked``: 1 if a box stands on the straight way from the start to the goal, on the
  trial's obstacle map (:func:`amtc.envs.raster.segment_crosses`), else 0; empty in runs whose
  networks read no map (their trials keep none).

Distances are rounded to 0.1 mm, which keeps the file small.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from amtc.learning.trials import Trial, TrialRecord
from amtc.runs.run_dir import LATER_TRIAL_COLUMNS, TrialsWriter

DECIMALS = 4
"""Decimals (of a metre) kept of each position and distance."""


def trial_row(record: TrialRecord) -> dict:
    """The cells of one trial but ``episode`` and ``env_steps``, known once its episode ends."""
    x, y, yaw = record.start
    dx, dy = record.goal[0] - x, record.goal[1] - y
    cos, sin = math.cos(yaw), math.sin(yaw)
    return {
        "teacher": record.teacher_index,
        "trial": record.trial,
        "goal_x": round(cos * dx + sin * dy, DECIMALS),
        "goal_y": round(cos * dy - sin * dx, DECIMALS),
        "goal_distance": round(record.goal_distance, DECIMALS),
        "success": int(record.success),
        "final_distance": round(record.final_distance, DECIMALS),
        "student_steps": record.student_steps,
        "student_reward": record.student_reward,
        "teacher_reward": record.teacher_reward,
        "goal_blocked": None if record.goal_blocked is None else int(record.goal_blocked),
    }


class TrialLog:
    """Holds each game's trials until their episode ends, then writes them to ``writer``."""

    def __init__(self, writer: TrialsWriter, num_games: int):
        self.writer = writer
        self._pending: list[list[dict]] = [[] for _ in range(num_games)]

    def add(self, trials: Sequence[Trial], episodes: int, env_steps: int) -> None:
        """Take the trials of one batch (in the order :class:`amtc.learning.trials.TrialAssembler`
        gives them); ``episodes`` finished before the batch, ``env_steps`` at its end. The rows of
        every episode that ended are written, in one append."""
        finished = []
        for trial in trials:
            record = trial.record
            pending = self._pending[record.game]
            pending.append(trial_row(record))
            if record.ends_episode:
                episodes += 1
                finished += [{"episode": episodes, "env_steps": env_steps, **row} for row in pending]
                pending.clear()
        self.writer.append(finished)

    def state_dict(self) -> dict:
        """The rows of the episodes in progress, game by game (for an exact resume)."""
        return {"pending": [[dict(row) for row in rows] for rows in self._pending]}

    def load_state_dict(self, state: dict | None) -> None:
        """Restore :meth:`state_dict`; None (a checkpoint from before this log) holds nothing, so
        the episodes then in progress are written without their earlier trials. Rows saved before a
        later column existed get it empty."""
        if state is None:
            self._pending = [[] for _ in self._pending]
            return
        if len(state["pending"]) != len(self._pending):
            raise ValueError(f"saved trial log has {len(state['pending'])} games, this one {len(self._pending)}")
        blank = dict.fromkeys(LATER_TRIAL_COLUMNS)
        self._pending = [[{**blank, **row} for row in rows] for rows in state["pending"]]
