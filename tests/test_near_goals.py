"""A no-curriculum run with ``game.goal_distance`` trains, and its student's goals all lie that far
from their starts (the study's ``no-curriculum-near`` baseline)."""

import csv

from amtc.experiment.train import train
from amtc.runs.config import load_config


def test_a_no_curriculum_run_with_near_goals_trains_on_goals_that_far(tmp_path):
    config = load_config("smoke", ["game.curriculum=none", "bc.weight=0", "game.goal_distance=[2.0,5.0]",
                                   "episodes=2"])
    out, finished = train(config, tmp_path / "near")
    assert finished
    with open(out / "trials.csv", newline="") as file:
        trials = list(csv.DictReader(file))
    assert trials and all(2.0 <= float(row["goal_distance"]) <= 5.0 for row in trials)
