"""Part B's tables: how widely teachers spread their goals, and why the student misses."""

import csv
import math

import numpy as np
import pytest

from amtc.experiment.final_attempts import COLUMNS
from benchmarks.study import misses, spread
from benchmarks.study.spread import goal_entropy, window_curve


def test_the_entropy_of_goals_counts_their_cells():
    assert goal_entropy(np.array([0.1, 0.2, 0.9]), np.array([0.5, 0.5, 0.1])) == 0.0  # one cell
    assert goal_entropy(np.array([0.5, 1.5, 2.5, 3.5]), np.zeros(4)) == pytest.approx(2.0)
    assert goal_entropy(np.array([0.5, 0.5, 1.5, 1.5]), np.zeros(4)) == pytest.approx(1.0)
    assert goal_entropy(np.array([-0.5, 0.5]), np.zeros(2)) == pytest.approx(1.0)  # either side of 0
    assert math.isnan(goal_entropy(np.array([]), np.array([])))


def trials(teachers, goals, blocked=None):
    n = len(goals)
    data = {"episode": np.arange(n) // teachers + 1.0, "teacher": np.arange(n) % teachers * 1.0,
            "goal_x": np.array([g[0] for g in goals]), "goal_y": np.array([g[1] for g in goals])}
    if blocked is not None:
        data["goal_blocked"] = np.array(blocked, float)
    return data


def test_windows_take_the_same_number_of_each_teachers_goals_whatever_its_share_of_episodes():
    # two teachers: teacher 0 always in one cell, teacher 1 in a new cell every goal
    goals = [(0.5, 0.5) if k % 2 == 0 else (k + 0.5, 0.5) for k in range(40)]
    data = trials(2, goals, blocked=[k % 4 == 1 for k in range(40)])
    zero, one = window_curve(data, 0, window=10), window_curve(data, 1, window=10)
    assert list(zero["entropy"]) == [0.0, 0.0] and one["entropy"] == pytest.approx([math.log2(10)] * 2)
    assert list(zero["episode"]) == [10.0, 20.0] and list(one["episode"]) == [10.0, 20.0]
    assert one["blocked"] == pytest.approx([0.5, 0.5]) and list(zero["blocked"]) == [0.0, 0.0]
    assert math.isnan(window_curve(trials(2, goals), 0, window=10)["blocked"][0])
    assert len(window_curve(data, None, window=10, step=5)["episode"]) == 7


def write_attempts(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=COLUMNS)
        writer.writeheader()
        for k, (set_name, bearing, blocked, success, collided) in enumerate(rows):
            writer.writerow({**{c: 0 for c in COLUMNS}, "set": set_name, "case": k, "goal_bearing": bearing,
                             "goal_blocked": blocked, "success": success, "collided": collided})


def test_misses_are_broken_down_by_where_the_goal_lay_and_how_the_attempt_ended(tmp_path, capsys):
    write_attempts(tmp_path / "1x4" / "seed0" / "final_attempts.csv",
                   [("test", 10, 0, 1, 0), ("test", 170, 0, 0, 0), ("test", 20, 1, 0, 1), ("train", 0, 0, 0, 0)])
    write_attempts(tmp_path / "1x4" / "seed1" / "final_attempts.csv", [("test", -120, 1, 1, 0), ("test", 5, 0, 0, 1)])
    write_attempts(tmp_path / "4x1" / "seed0" / "final_attempts.csv", [("test", 5, 0, 1, 0), ("test", 100, 0, 1, 0)])
    assert misses.main([str(tmp_path), "--conditions", "1x4", "4x1", "no-bc"]) == 0
    table = [line for line in (tmp_path / "misses.md").read_text().splitlines() if line.startswith("| ")][1:]
    cells = [[cell.strip() for cell in line.strip("|").split("|")] for line in table]
    assert cells[0] == ["1x4 (worst)", "2", "5", "0.40", "1 / 2", "0 / 1", "1 / 2",
                        "1", "0", "0", "1", "1", "0"]
    assert cells[1][:4] == ["4x1 (best)", "1", "2", "1.00"] and cells[1][7:] == ["0"] * 6
    assert misses.main([str(tmp_path / "nothing")]) == 2 and "no final_attempts.csv" in capsys.readouterr().err


def test_the_spread_table_gives_each_teacher_and_the_pool_for_each_condition(tmp_path):
    from amtc.runs.config import load_config, save_config

    for condition, teachers in (("1x4", 1), ("4x1", 4)):
        run = tmp_path / condition / "seed0"
        run.mkdir(parents=True)
        save_config(load_config("default", [f"game.n_teachers={teachers}", f"game.goals_per_teacher={4 // teachers}"]),
                    run / "config.yaml")
        with open(run / "trials.csv", "w", newline="") as file:
            writer = csv.writer(file)
            writer.writerow(["episode", "teacher", "goal_x", "goal_y", "goal_blocked"])
            for k in range(400):
                writer.writerow([k // 4 + 1, k % teachers, (k % 7) + 0.5 if teachers == 4 else 0.5, 0.5, ""])
    written = spread.write_spread(tmp_path, ["1x4", "4x1"], tmp_path)
    text = written[0].read_text()
    assert "| 1x4 | 1 | 0.00 | 0.00 | - |" in text
    assert "| 4x1 | 1 | " in text and written[1].is_file()
