"""trials.csv: each trial's goal in its start pose's frame, written when its episode ends, numbered
as the run counts episodes, and continued exactly from a checkpoint's held rows."""

import dataclasses
import math

import numpy as np
import pytest

from amtc.learning.trials import Trial, TrialRecord
from amtc.runs.run_dir import TrialsWriter
from amtc.runs.trial_log import TrialLog, trial_row


def record(game, trial, ends, start=(0.0, 0.0, 0.0), goal=(2.0, 0.0), success=True):
    distance = math.hypot(goal[0] - start[0], goal[1] - start[1])
    return TrialRecord(teacher_index=trial // 2, success=success, student_reward=5.0 if success else 0.0,
                       teacher_reward=-5.0 if success else 5.0, goal_distance=distance, student_steps=7,
                       teacher_steps=10, game=game, trial=trial, ends_episode=ends, start=start, goal=goal,
                       final_distance=0.5 if success else 1.5)


def trials(*records):
    return [Trial(None, None, None, r) for r in records]


def test_the_goal_is_given_in_the_start_poses_frame():
    ahead = trial_row(record(0, 0, False, start=(1.0, 2.0, math.pi / 2), goal=(1.0, 5.0)))
    assert (ahead["goal_x"], ahead["goal_y"], ahead["goal_distance"]) == pytest.approx((3.0, 0.0, 3.0))
    left = trial_row(record(0, 0, False, start=(0.0, 0.0, 0.0), goal=(0.0, 2.0)))
    assert (left["goal_x"], left["goal_y"]) == pytest.approx((0.0, 2.0))
    behind_right = trial_row(record(0, 0, False, start=(0.0, 0.0, math.pi), goal=(1.0, 1.0)))
    assert (behind_right["goal_x"], behind_right["goal_y"]) == pytest.approx((-1.0, -1.0))


def test_rows_are_written_when_their_episode_ends_numbered_as_the_run_counts_episodes(tmp_path):
    log = TrialLog(TrialsWriter(tmp_path / "trials.csv"), num_games=2)
    log.add(trials(record(0, 0, False), record(0, 1, True), record(1, 0, False)), episodes=0, env_steps=64)
    assert [(r["episode"], r["trial"], r["env_steps"]) for r in log.writer.rows()] == [(1, 0, 64), (1, 1, 64)]
    log.add(trials(record(0, 0, False), record(1, 1, True, success=False)), episodes=1, env_steps=128)
    rows = log.writer.rows()
    assert [(r["episode"], r["trial"]) for r in rows] == [(1, 0), (1, 1), (2, 0), (2, 1)]
    assert rows[2]["env_steps"] == 128 and (rows[3]["success"], rows[3]["final_distance"]) == (0, 1.5)


def test_a_log_restored_from_its_state_writes_what_the_original_writes(tmp_path):
    original = TrialLog(TrialsWriter(tmp_path / "a.csv"), num_games=2)
    original.add(trials(record(0, 0, False), record(1, 0, False)), episodes=0, env_steps=10)
    restored = TrialLog(TrialsWriter(tmp_path / "b.csv"), num_games=2)
    restored.load_state_dict(original.state_dict())
    for log in (original, restored):
        log.add(trials(record(1, 1, True), record(0, 1, True)), episodes=0, env_steps=20)
    assert [(r["episode"], r["trial"]) for r in restored.writer.rows()] == [(1, 0), (1, 1), (2, 0), (2, 1)]
    assert restored.writer.rows() == original.writer.rows()
    with pytest.raises(ValueError, match="3 games"):
        restored.load_state_dict({"pending": [[], [], []]})


def test_a_goal_behind_a_box_is_marked_blocked_on_the_trials_map_as_the_exact_geometry_says():
    from amtc.envs import raster
    from amtc.envs.layouts import Box, RandomLayout, crosses

    rng = np.random.default_rng(5)
    checked = agree = 0
    for _ in range(40):
        layout = RandomLayout().sample(rng)
        grid = raster.obstacle_map(layout)
        for _ in range(10):
            start, goal = rng.uniform(-9, 9, 2), rng.uniform(-9, 9, 2)
            if min(b.distance(*start) for b in layout) < 0.5 or min(b.distance(*goal) for b in layout) < 0.5:
                continue
            checked += 1
            agree += raster.segment_crosses(grid, start, goal) == crosses(layout, start, goal)
    assert checked > 200 and agree / checked > 0.97  # they differ only where a segment grazes a box's pixel
    box = (Box(3.0, 0.0, 2.0, 2.0),)
    assert raster.segment_crosses(raster.obstacle_map(box), (0.0, 0.0), (6.0, 0.0))
    assert not raster.segment_crosses(raster.obstacle_map(box), (0.0, 3.0), (6.0, 3.0))


@pytest.mark.parametrize("blocked, cell", [(None, None), (True, 1), (False, 0)])
def test_goal_blocked_is_written_as_1_0_or_empty_when_the_trial_kept_no_map(blocked, cell):
    row = trial_row(dataclasses.replace(record(0, 0, False), goal_blocked=blocked))
    assert row["goal_blocked"] == cell


def test_pending_rows_saved_before_goal_blocked_existed_are_written_with_it_empty(tmp_path):
    log = TrialLog(TrialsWriter(tmp_path / "trials.csv"), num_games=1)
    old_row = {key: value for key, value in trial_row(record(0, 0, False)).items() if key != "goal_blocked"}
    log.load_state_dict({"pending": [[old_row]]})
    log.add(trials(record(0, 1, True)), episodes=0, env_steps=10)
    assert [row["goal_blocked"] for row in log.writer.rows()] == [None, None]
