"""A run's last evaluation, attempt by attempt: ``final_attempts.csv``.

Why: a success rate says how often the student misses, not why. When a run ends, every attempt of
its last evaluation (every set, the harder one included) is written with the geometry of its case
and how it ended, so the misses can be broken down later (``benchmarks/study/misses.py``): goals
behind the car, goals behind a box, collisions, time-outs.

Columns (:data:`COLUMNS`), one row per attempt, in the order of the sets and of their cases:

- ``set`` (``train`` for the held-out goals, ``racetrack``, ``test``, ``test_racetrack``, ``hard``),
  ``case``: the case's index in its set;
- ``start_x``, ``start_y``, ``start_yaw`` (rad), ``goal_x``, ``goal_y``: the case, in the world frame;
- ``goal_distance``: from the start to the goal (m); ``goal_bearing``: the goal seen from the start
  pose, in degrees, 0 straight ahead, positive to the left, in (-180, 180];
- ``goal_blocked``: 1 if the straight segment from the start to the goal crosses a box
  (:func:`amtc.envs.layouts.crosses`), else 0;
- ``success``: 1 if the student reached the goal; ``steps``: the steps it took; ``final_distance``:
  its distance to the goal when the attempt ended (m); ``collided``: 1 if the car touched a wall
  or a box during the attempt (:meth:`amtc.envs.world.CarWorld.touching`).

Positions and distances are rounded to 0.1 mm, the bearing to 0.01 degree.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from amtc.envs.layouts import crosses
from amtc.experiment.evaluation import EvalCase, EvalResult
from amtc.runs.files import atomic_write_bytes

COLUMNS = ("set", "case", "start_x", "start_y", "start_yaw", "goal_x", "goal_y", "goal_distance", "goal_bearing",
           "goal_blocked", "success", "steps", "final_distance", "collided")
DECIMALS = 4


def goal_bearing(case: EvalCase) -> float:
    """The goal seen from the start pose (degrees, 0 ahead, positive to the left, in (-180, 180])."""
    x, y, yaw = case.start
    angle = math.degrees(math.atan2(case.goal[1] - y, case.goal[0] - x) - yaw)
    return angle - 360.0 * math.ceil((angle - 180.0) / 360.0)


def attempt_rows(name: str, cases: Sequence[EvalCase], result: EvalResult) -> list[dict]:
    """The rows of one set's attempts; ``result`` must have been evaluated with ``contacts``."""
    if result.attempt_collided is None:
        raise ValueError("the attempts' collisions were not recorded: evaluate with contacts=True")
    if len(cases) != result.n_attempts:
        raise ValueError(f"set {name}: {len(cases)} cases but {result.n_attempts} attempts")
    rows = []
    for index, case in enumerate(cases):
        rows.append({
            "set": name, "case": index,
            "start_x": round(case.start[0], DECIMALS), "start_y": round(case.start[1], DECIMALS),
            "start_yaw": round(case.start[2], DECIMALS),
            "goal_x": round(case.goal[0], DECIMALS), "goal_y": round(case.goal[1], DECIMALS),
            "goal_distance": round(case.distance, DECIMALS), "goal_bearing": round(goal_bearing(case), 2),
            "goal_blocked": int(crosses(case.layout, case.start, case.goal)),
            "success": int(result.attempt_success[index]), "steps": int(result.attempt_steps[index]),
            "final_distance": round(float(result.attempt_distance[index]), DECIMALS),
            "collided": int(result.attempt_collided[index]),
        })
    return rows


def write_final_attempts(path: str | Path, sets: Mapping[str, Sequence[EvalCase]],
                         results: Mapping[str, EvalResult]) -> None:
    """Write every set's attempts to ``path`` at once (atomically)."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for name, cases in sets.items():
        writer.writerows(attempt_rows(name, cases, results[name]))
    atomic_write_bytes(Path(path), text.getvalue().encode("utf-8"))
