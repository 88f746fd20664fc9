"""Games in worker processes (``collector.processes``): same rows, movable checkpoints, errors."""

import os
import signal

import numpy as np
import pytest
import torch
from uniform_policy import uniform_curriculum_policy

from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.collector import make_collector

pytestmark = pytest.mark.slow  # subprocesses and whole runs: not in the quick lane (-m "not slow")

# Episodes of 2 trials x 11 turns: 3 batches of 8 turns cross an episode end and its reset.
GAME = dict(n_teachers=2, goals_per_teacher=1, teacher_steps=6, student_steps=5, layout="random")


def collect(env, batches, seed=0, turns=8):
    torch.manual_seed(seed)
    collector = make_collector(env, uniform_curriculum_policy(env.n_teachers),
                               frames_per_batch=env.batch_size[0] * turns)
    iterator = iter(collector)
    out = [next(iterator).clone() for _ in range(batches)]
    collector.shutdown()
    return out


def same(first, second):
    assert len(first) == len(second)
    for a, b in zip(first, second):
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(True, True):
            assert torch.equal(a[key], b[key]), key


@pytest.mark.parametrize("curriculum", ["teachers", "none"])
def test_rows_are_the_same_with_the_games_in_worker_processes(curriculum):
    batches = {}
    for processes in (1, 3):
        env = TeacherStudentBatchEnv(3, curriculum=curriculum, seed=5, processes=processes, **GAME)
        assert env.processes == processes
        batches[processes] = collect(env, 3)
        env.close()
    assert any(bool(batch["next", "done"].any()) for batch in batches[1]), "no episode ended"
    same(batches[1], batches[3])


def test_a_checkpoint_of_the_games_continues_the_same_in_any_number_of_processes():
    env = TeacherStudentBatchEnv(3, seed=2, processes=2, **GAME)
    collect(env, 1)
    state = env.state_dict()
    env.close()
    continued = []
    for processes in (1, 3):
        env = TeacherStudentBatchEnv(3, seed=2, processes=processes, **GAME)
        env.load_state_dict(state)
        continued.append(collect(env, 2, seed=9))
        env.close()
    same(*continued)
    # The restored rows come first: the continuation starts where the saved env stood.
    assert torch.equal(continued[0][0]["student", "state"][:, 0], state_rows(state, "student"))


def state_rows(state, group):
    return torch.stack([torch.as_tensor(row[group]["state"]) if row[group] is not None
                        else torch.zeros(9 if group == "student" else 7) for row in state["rows"]])


def test_a_bad_action_for_a_worker_game_is_raised_here_and_the_env_still_closes():
    env = TeacherStudentBatchEnv(2, seed=0, processes=2, **GAME)
    td = env.reset()
    td["action"] = torch.tensor([[0.5, 0.0], [float("nan"), 0.0]])
    with pytest.raises(ValueError, match="action must be finite") as raised:
        env.step(td)
    assert "raised in the game worker process" in "".join(raised.value.__notes__)
    worker = env._shards[1]._process
    env.close()
    assert worker.poll() is not None


def test_a_worker_that_died_is_an_error_naming_it():
    env = TeacherStudentBatchEnv(2, seed=0, processes=2, **GAME)
    td = env.reset()
    worker = env._shards[1]._process
    os.kill(worker.pid, signal.SIGKILL)
    worker.wait()
    td["action"] = torch.zeros(2, 2)
    with pytest.raises(RuntimeError, match=f"game worker process {worker.pid} exited"):
        env.step(td)
    env.close()


@pytest.mark.parametrize("processes", [0, 4, 1.5, True])
def test_processes_must_be_between_one_and_the_number_of_games(processes):
    with pytest.raises(ValueError, match="processes must be an int in \\[1, num_games = 3\\]"):
        TeacherStudentBatchEnv(3, processes=processes, **GAME)


def test_views_are_written_into_shared_memory_by_the_worker():
    env = TeacherStudentBatchEnv(2, seed=0, processes=2, **GAME)
    td = env.reset()
    # Game 1 lives in the child; its map reaches this process through the shared arrays.
    car = td["teacher", "occupancy"][1, 0]
    assert car.any() and not np.shares_memory(car.numpy(), env._views["teacher"]["occupancy"])
    assert torch.equal(car, torch.from_numpy(env._views["teacher"]["occupancy"][1, 0]))
    env.close()


def test_after_an_error_in_one_shard_the_next_call_gets_fresh_answers_from_all():
    env = TeacherStudentBatchEnv(3, seed=0, processes=3, **GAME)
    td = env.reset()
    td["action"] = torch.tensor([[float("nan"), 0.0], [0.5, 0.0], [float("inf"), 0.0]])
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(td)
    # No answer of the failed step is left behind: a full state read answers for all 3 games.
    state = env.state_dict()
    assert len(state["games"]) == 3 and all(isinstance(game, dict) for game in state["games"])
    env.close()
