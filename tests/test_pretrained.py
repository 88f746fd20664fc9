"""The students shipped in ``amtc/students/``: they reach the success their files document on their
preset's held-out sets, act in the Gymnasium env and in the AEC game, and ``python -m
amtc.evaluate --pretrained`` shows them without a run folder."""

import gymnasium
import numpy as np
import pytest
import torch

import amtc
from amtc import teacher_student_v0
from amtc.experiment.builders import evaluate, make_eval_sets
from amtc.experiment.cli import evaluate_main
from amtc.experiment.pretrained import available, pretrained
from amtc.runs.files import UserError

SHIPPED = ("cpu-random", "default")


def test_the_default_and_random_layout_students_ship_with_their_runs_provenance():
    assert set(SHIPPED) <= set(available())
    for name in SHIPPED:
        info = pretrained(name).info
        assert info["command"].startswith("python -m amtc.train") and len(info["commit"]) >= 7
        assert info["episode"] >= info["config"]["episodes"], "a finished run's last checkpoint"


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.slow
def test_a_shipped_student_reaches_its_documented_success(name):
    student = pretrained(name)
    sets = make_eval_sets(student.config, test=True)
    results = evaluate(student.actor, sets, student.config, torch.device("cpu"))
    assert set(student.info["success"]) == set(sets) >= {"train", "racetrack", "test", "test_racetrack"}
    # Equal on the machine that wrote the file. Elsewhere float arithmetic that differs in the last bits
    # flips goals decided at the success radius: one in the empty arena; among obstacles, where a
    # graze or a collision amplifies the difference, up to 3 of 50 (measured on one AMD EPYC with its
    # default arithmetic, oneDNN off and MKL_CBWR=COMPATIBLE: 0.58-0.60 against 0.64 held-out,
    # 0.52-0.56 against 0.58 test).
    goals_either_way = 1 if student.config.game.layout == "empty" else 4
    for set_name, documented in student.info["success"].items():
        assert abs(results[set_name].success_rate - documented) <= goals_either_way / len(sets[set_name]), set_name


def test_the_default_student_drives_to_a_goal_in_the_gymnasium_env():
    student = amtc.pretrained("default")
    env = gymnasium.make("amtc/GoalReaching-v0", layout="empty", max_steps=90)
    reached = []
    for goal in [(3.0, 0.0), (0.0, 3.0), (-2.0, -2.5)]:
        observation, info = env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0), "goal": goal})
        terminated = truncated = False
        while not (terminated or truncated):
            action = student(observation)
            assert env.action_space.contains(action)
            observation, reward, terminated, truncated, info = env.step(action)
        reached.append(info["success"])
    env.close()
    assert reached[:2] == [True, True], "ahead and to the side are the easy goals"


def test_the_default_student_plays_the_student_in_the_aec_game():
    student = amtc.pretrained("default")
    game = teacher_student_v0.env(n_teachers=1, goals_per_teacher=2, teacher_steps=20, student_steps=90,
                                  layout="empty")
    game.reset(seed=0)
    rng = np.random.default_rng(0)
    student_turns = 0
    for agent in game.agent_iter():
        observation, _, terminated, truncated, _ = game.last()
        if terminated or truncated:
            action = None
        elif agent == "student_0":
            action, student_turns = student(observation), student_turns + 1
            assert game.action_space(agent).contains(action)
        else:
            action = np.array([1.0, rng.uniform(-0.6, 0.6)], dtype=np.float32)
        game.step(action)
    game.close()
    assert student_turns > 0


def test_bad_observations_and_names_are_clear_errors():
    student = pretrained("default")
    with pytest.raises(ValueError, match="'state' and 'occupancy'"):
        student(np.zeros(9))
    with pytest.raises(ValueError, match="expected state"):
        student({"state": np.zeros(7, np.float32), "occupancy": np.zeros((3, 75, 75), np.uint8)})
    with pytest.raises(UserError, match="no pretrained student 'nope'.*default"):
        pretrained("nope")


@pytest.mark.slow
def test_evaluate_shows_a_shipped_student_with_no_run_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    gif = tmp_path / "demo.gif"
    assert evaluate_main(["--pretrained", "default", "--gif", str(gif), "--gif-attempts", "1"]) == 0
    out = capsys.readouterr().out
    student = pretrained("default")
    assert f"pretrained student 'default': episode {student.info['episode']}" in out
    assert f"| held-out | 50 | {student.held_out_success:.3f} |" in out
    assert gif.stat().st_size > 10_000


@pytest.mark.parametrize("argv, message", [
    (["--pretrained", "nope"], "no pretrained student 'nope'"),
    ([], "either a run folder or --pretrained"),
    (["some_run", "--pretrained", "default"], "either a run folder or --pretrained"),
])
def test_evaluate_names_what_is_wrong_with_its_student(argv, message, capsys):
    assert evaluate_main(argv) == 2
    assert message in capsys.readouterr().err
