"""final_attempts.csv: every attempt of a run's last evaluation, with its case's geometry."""

import csv
import math

import numpy as np
import pytest

from amtc.envs.layouts import Box
from amtc.experiment.evaluation import EvalCase, EvalResult
from amtc.experiment.final_attempts import COLUMNS, goal_bearing, write_final_attempts


def result(success, collided):
    n = len(success)
    return EvalResult(success_rate=float(np.mean(success)), final_distance=1.0, steps_to_goal=math.nan,
                      n_attempts=n, attempt_success=np.array(success), attempt_distance=np.full(n, 1.5),
                      attempt_steps=np.full(n, 90), attempt_collided=None if collided is None else np.array(collided))


@pytest.mark.parametrize("start, goal, bearing", [((0, 0, 0), (5, 0), 0.0), ((0, 0, 0), (0, 5), 90.0),
                                                  ((0, 0, 0), (0, -5), -90.0), ((0, 0, 0), (-5, 0), 180.0),
                                                  ((1, 1, math.pi / 2), (1, -4), 180.0),
                                                  ((0, 0, math.pi), (0, -5), 90.0)])
def test_the_bearing_is_the_goal_seen_from_the_start_pose(start, goal, bearing):
    assert goal_bearing(EvalCase((), start, goal)) == pytest.approx(bearing, abs=1e-9)


def test_every_attempt_is_written_with_its_set_case_blocking_box_and_outcome(tmp_path):
    box = (Box(3.0, 0.0, 2.0, 2.0),)
    sets = {"train": [EvalCase(box, (0.0, 0.0, 0.0), (6.0, 0.0)), EvalCase(box, (0.0, -6.0, 0.0), (4.0, -6.0))],
            "hard": [EvalCase((), (0.0, 0.0, 0.0), (-6.0, 0.0))]}
    results = {"train": result([False, True], [True, False]), "hard": result([False], [False])}
    path = tmp_path / "final_attempts.csv"
    write_final_attempts(path, sets, results)
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    assert list(rows[0]) == list(COLUMNS)
    assert [(r["set"], r["case"], r["goal_blocked"], r["success"], r["collided"]) for r in rows] == [
        ("train", "0", "1", "0", "1"), ("train", "1", "0", "1", "0"), ("hard", "0", "0", "0", "0")]
    assert float(rows[2]["goal_bearing"]) == 180.0 and float(rows[0]["goal_distance"]) == 6.0


def test_attempts_evaluated_without_contacts_are_refused(tmp_path):
    with pytest.raises(ValueError, match="evaluate with contacts=True"):
        write_final_attempts(tmp_path / "f.csv", {"train": [EvalCase((), (0, 0, 0), (5, 0))]},
                             {"train": result([True], None)})
    assert not (tmp_path / "f.csv").exists()
