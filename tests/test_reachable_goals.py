import math

import pytest

from amtc.envs.layouts import EMPTY
from amtc.experiment.evaluation import EvalCase
from benchmarks.learning.reachable_goals import reachable


def case(bearing_degrees, distance, yaw=0.3):
    angle = yaw + math.radians(bearing_degrees)
    return EvalCase(EMPTY, (0.0, 0.0, yaw), (distance * math.cos(angle), distance * math.sin(angle)))


def test_pursuit_reaches_a_goal_ahead_a_turn_reaches_one_behind_and_time_bounds_both():
    ahead, behind, far_behind = case(10, 3.0), case(170, 2.5), case(175, 4.9)
    assert reachable([ahead, behind], max_steps=90, success_radius=1.0).tolist() == [True, True]
    assert reachable([behind, far_behind], max_steps=30, success_radius=1.0).tolist() == [False, False]


@pytest.mark.slow
def test_margins_count_the_turns_that_reach_a_goal_behind_and_the_fewest_steps_they_need():
    from benchmarks.learning.reachable_goals import family, margins

    behind = case(170, 2.5)
    ((count, fewest),) = margins([behind], max_steps=90, success_radius=1.0)
    assert 0 < count < len(family(turning_only=True)) and fewest <= 90
    assert margins([behind], max_steps=fewest, success_radius=1.0)[0][1] == fewest
    assert margins([behind], max_steps=fewest - 1, success_radius=1.0) == [(0, None)]
