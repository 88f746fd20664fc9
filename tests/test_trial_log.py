"""trials.csv: each trial's goal in its start pose's frame, written when its episode ends, numbered
as the run counts episodes, and continued exactly from a checkpoint's held rows."""

import math

import pytest

from amtc.experiment.run_dir import TrialsWriter
from amtc.experiment.trial_log import TrialLog, trial_row
from amtc.learning.trials import Trial, TrialRecord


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
