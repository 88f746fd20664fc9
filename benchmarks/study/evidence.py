"""What decides a comparison: each run's score on a measure, at a common point of one axis, and
the probability of improvement of one condition's runs over another's.

Why two axes: the conditions without teachers take fewer env steps an episode (no teacher
drives), so a comparison with one of them is made at equal env steps, teachers' steps included
(each run's last evaluation at or before the env steps the shortest run of either condition
reached): the teachers' driving is part of what the method costs. Every other comparison is made
at equal episodes: each run's last evaluation, at the end of the base's episodes (a run may end
a few episodes past them, the games finishing in lock-step, so the end is each run's own), where
the conditions take about the same env steps and exactly the same student trials and updates.
The student's reward (C4) is its mean over all of a run's evaluations, on neither axis.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from benchmarks.study.claims import REWARD
from benchmarks.study.intervals import RESAMPLES, SEED, Estimate, improvement
from benchmarks.study.study_folder import COLUMNS, Columns, Study

EPISODES = "episodes"
ENV_STEPS = "env steps"
WHOLE_RUN = "whole run"
AXES = (EPISODES, ENV_STEPS)


@dataclass(frozen=True)
class Evidence:
    """P(``better`` > ``worse``) on ``measure`` at ``at`` on ``axis`` (None: each run's end)."""

    better: str
    worse: str
    measure: str
    axis: str
    at: float | None
    estimate: Estimate


def deciding_axis(better: str, worse: str, teachers: Mapping[str, bool]) -> str:
    """Env steps when either condition has no teachers, else episodes."""
    return EPISODES if teachers.get(better, True) and teachers.get(worse, True) else ENV_STEPS


def axis_column(axis: str, columns: Columns) -> str:
    return columns.env_steps if axis == ENV_STEPS else columns.episodes


def common_point(study: Study, conditions: Sequence[str], axis: str, columns: Columns) -> float | None:
    """Where every run of ``conditions`` has been on ``axis``: the smallest end among them (None
    when they have no runs)."""
    ends = [run.end(axis_column(axis, columns)) for name in conditions for run in study.runs.get(name, [])]
    return min(ends) if ends else None


def scores(study: Study, condition: str, measure: str, axis: str, at: float | None,
           columns: Columns = COLUMNS, window: int = 1) -> list[float]:
    """Each run's score: the mean of its last ``window`` evaluations of ``measure`` at or before
    ``at`` on ``axis``, or for the reward its mean over the whole run."""
    runs = study.runs.get(condition, [])
    if measure == REWARD:
        return [run.mean(columns.reward) for run in runs]
    return [run.final(getattr(columns, measure), axis_column(axis, columns), at, window) for run in runs]


def compare(study: Study, better: str, worse: str, measure: str, axis: str, columns: Columns = COLUMNS, *,
            resamples: int = RESAMPLES, seed: int = SEED) -> Evidence:
    """The probability of improvement of ``better`` over ``worse`` on ``measure``: at each run's
    end on the episodes axis, at the env steps both conditions' runs reached on the env-steps
    axis, over the whole run for the reward."""
    if measure == REWARD:
        axis, at = WHOLE_RUN, None
    else:
        at = common_point(study, (better, worse), axis, columns) if axis == ENV_STEPS else None
    estimate = improvement(scores(study, better, measure, axis, at, columns),
                           scores(study, worse, measure, axis, at, columns), resamples=resamples, seed=seed)
    return Evidence(better, worse, measure, axis, at, estimate)
