"""The exporter refuses what would lose a shipped student or ship a wrong one (an existing name, an
unfinished run, a name that is a path, a folder it cannot write), and a pretrained student refuses
names, devices and inputs it cannot use, each with an error that says what is wrong."""

import re
import shutil

import numpy as np
import pytest
import torch
import yaml
from tensordict import TensorDict

from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.experiment.cli import evaluate_main
from amtc.experiment.pretrained import STUDENTS_DIR, available, export_student, main, pretrained
from amtc.experiment.train import train
from amtc.runs.config import load_config
from amtc.runs.files import UserError

COMMAND = "python -m amtc.train --config smoke"
RULE = re.escape("[A-Za-z0-9][A-Za-z0-9_-]*")
"""The name rule as the errors spell it (literal here, so that these tests fail on code without it)."""


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A smoke run trained to its end (4 episodes, a checkpoint after each, the two newest kept)."""
    run, finished = train(load_config("smoke"), tmp_path_factory.mktemp("runs") / "smoke")
    assert finished
    return run


@pytest.fixture(scope="module")
def unfinished_run(finished_run, tmp_path_factory):
    """The smoke run as a kill between its checkpoints of episodes 3 and 4 leaves it."""
    run = tmp_path_factory.mktemp("runs") / "killed"
    shutil.copytree(finished_run, run)
    for file in (run / "checkpoints").glob("episode_00000004.pt*"):
        file.unlink()
    return run


@pytest.fixture(scope="module")
def student():
    return pretrained("default")


def export(run, name, folder, *flags, commit="abc123"):
    """The exporter's command line, as a user runs it: its exit status."""
    return main([str(run), name, "--commit", commit, "--command", COMMAND, "--folder", str(folder), *flags])


def error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    return err


def snapshot(folder):
    return {path.name: (path.read_bytes(), path.stat().st_mtime_ns) for path in sorted(folder.iterdir())}


# The exporter ------------------------------------------------------------------------------------


def test_an_existing_name_is_refused_without_force(finished_run, tmp_path, capsys):
    assert export(finished_run, "taken", tmp_path) == 0
    before = snapshot(tmp_path)
    capsys.readouterr()
    assert export(finished_run, "taken", tmp_path, commit="def456") == 2
    err = error_line(capsys)
    assert "taken" in err and "--force" in err
    assert snapshot(tmp_path) == before, "nothing written"

    (tmp_path / "taken.pt").unlink()
    assert export(finished_run, "taken", tmp_path, commit="def456") == 2, "one of the two files is enough"
    error_line(capsys)
    with pytest.raises(UserError, match="force"):
        export_student(finished_run, "taken", commit="def456", command=COMMAND, folder=tmp_path)

    assert export(finished_run, "taken", tmp_path, "--force", commit="def456") == 0
    assert pretrained("taken", folder=tmp_path).info["commit"] == "def456"


def test_an_unfinished_run_is_refused_unless_asked_for_and_the_yaml_says_whether_it_finished(
        finished_run, unfinished_run, tmp_path, capsys):
    folder = tmp_path / "students"
    assert export(unfinished_run, "early", folder) == 2
    err = error_line(capsys)
    assert "episode 3" in err and "4 episodes" in err and "--unfinished" in err
    assert not folder.exists(), "nothing written"

    assert export(unfinished_run, "early", folder, "--unfinished") == 0
    info = yaml.safe_load((folder / "early.yaml").read_text())
    assert (info["finished"], info["episode"], info["episodes"]) == (False, 3, 4)

    assert export(finished_run, "done", folder) == 0
    info = pretrained("done", folder=folder).info
    assert (info["finished"], info["episode"], info["episodes"]) == (True, 4, 4)

    for name in available():
        assert pretrained(name).info["episode"] > 0, "a shipped YAML without the new fields still loads"


@pytest.mark.parametrize("where", ["under a file", "a file"])
def test_a_folder_that_cannot_be_written_is_refused_before_the_evaluation(finished_run, tmp_path, capsys,
                                                                          monkeypatch, where):
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    folder = blocker / "students" if where == "under a file" else blocker

    def evaluate(*args, **kwargs):
        raise AssertionError("evaluated before the folder was checked")

    monkeypatch.setattr("amtc.experiment.builders.evaluate", evaluate)
    assert export(finished_run, "student", folder) == 2
    assert error_line(capsys).startswith(f"error: cannot write {folder}: ")
    assert blocker.read_text() == "not a folder"


def test_the_exporter_names_the_rule_a_name_must_follow(finished_run, tmp_path, capsys):
    with pytest.raises(UserError, match=RULE):
        export_student(finished_run, "../elsewhere", commit="abc123", command=COMMAND, folder=tmp_path)
    assert export(finished_run, "a/b", tmp_path) == 2
    assert re.search(RULE, error_line(capsys))
    assert list(tmp_path.iterdir()) == []


# Loading a student -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["../students/default", str(STUDENTS_DIR / "default"), "default.pt", "",
                                  "-default", "de fault", "default/", "default\n"])
def test_a_name_that_is_not_a_plain_name_is_refused_naming_the_rule_and_the_students(name):
    with pytest.raises(UserError, match=f"{RULE}.*default"):
        pretrained(name)


def test_evaluate_refuses_a_path_as_a_pretrained_name(capsys):
    assert evaluate_main(["--pretrained", "../students/default"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and re.search(RULE, err)


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available here")
@pytest.mark.parametrize("device", ["cuda", "cuda:0", torch.device("cuda")])
def test_cuda_where_torch_has_none_is_a_clear_error(device):
    with pytest.raises(UserError, match="cuda.*CUDA is not available"):
        pretrained("default", device=device)


@pytest.mark.parametrize("device", ["gpu7", "", 3.5])
def test_a_device_that_is_not_one_is_a_clear_error(device):
    with pytest.raises(UserError, match=re.escape(repr(device))):
        pretrained("default", device=device)


def test_a_torch_device_or_its_name_is_accepted():
    for device in (torch.device("cpu"), "cpu"):
        assert next(pretrained("default", device=device).actor.parameters()).device == torch.device("cpu")


# A student's input -------------------------------------------------------------------------------

MAP = (3, 75, 75)


@pytest.mark.parametrize("key, value, message", [
    ("state", np.full(9, np.nan, np.float32), "NaN or inf"),
    ("state", np.array([np.inf] + [0.0] * 8), "NaN or inf"),
    ("state", np.array([1e39] + [0.0] * 8), "NaN or inf"),
    ("state", np.float32(1.0), r"expected state \(9,\) or \(B, 9\), got \(\)"),
    ("state", np.zeros((1, 1, 9), np.float32), r"expected state \(9,\) or \(B, 9\), got \(1, 1, 9\)"),
    ("state", np.zeros(9, np.complex64), "state.*real numbers.*complex64"),
    ("state", np.array(["0"] * 9), "state.*real numbers.*<U1"),
    ("state", np.zeros(9, object), "state.*real numbers.*object"),
    ("state", np.zeros(9, bool), "state.*real numbers.*bool"),
    ("state", [[0.0] * 9, [0.0] * 8], "state.*not an array"),
    ("occupancy", np.zeros((2, 75, 75), np.uint8), r"expected occupancy \(3, 75, 75\).*got \(2, 75, 75\)"),
    ("occupancy", np.zeros((3, 10, 10), np.uint8), r"expected occupancy \(3, 75, 75\).*got \(3, 10, 10\)"),
    ("occupancy", np.zeros((1, *MAP), np.uint8), r"expected occupancy \(3, 75, 75\).*got \(1, 3, 75, 75\)"),
    ("occupancy", np.full(MAP, 255.7), "occupancy.*0 or 1.*255.7"),
    ("occupancy", np.full(MAP, -1), "occupancy.*0 or 1.*-1"),
    ("occupancy", np.full(MAP, 255, np.uint8), "occupancy.*0 or 1.*255"),
    ("occupancy", np.full(MAP, 0.5, np.float32), "occupancy.*0 or 1.*0.5"),
    ("occupancy", np.full(MAP, np.nan, np.float32), "occupancy.*0 or 1.*nan"),
    ("occupancy", np.zeros(MAP, np.complex64), "occupancy.*complex64"),
    ("occupancy", np.zeros(MAP, object), "occupancy.*object"),
])
def test_a_student_refuses_an_input_it_cannot_act_on(student, key, value, message):
    observation = {"state": np.zeros(9, np.float32), "occupancy": np.zeros(MAP, np.uint8)}
    observation[key] = value
    with pytest.raises(ValueError, match=message):
        student(observation)


def test_a_batch_refuses_a_map_batch_of_another_size(student):
    with pytest.raises(ValueError, match=r"expected occupancy \(3, 3, 75, 75\).*got \(2, 3, 75, 75\)"):
        student({"state": np.zeros((3, 9), np.float32), "occupancy": np.zeros((2, *MAP), np.uint8)})


@pytest.mark.parametrize("name", ["default", "cpu-random"])
def test_valid_inputs_get_the_actors_own_actions(name):
    """Single observations and batches, uint8, bool and float maps of 0/1, float64 states: the actions of
    the actor on the float32 state and uint8 map, to the bit."""
    student = pretrained(name)
    env = GoalReachingEnv(layout="random", max_steps=5)
    observations = [env.reset(seed=seed)[0] for seed in range(3)]
    env.close()
    states = np.stack([observation["state"] for observation in observations])
    maps = np.stack([observation["occupancy"] for observation in observations])
    assert states.dtype == np.float32 and maps.dtype == np.uint8 and maps.max() == 1
    with torch.no_grad():
        batch = TensorDict({"state": torch.from_numpy(states), "occupancy": torch.from_numpy(maps)}, batch_size=[3])
        expected = student.actor(batch).get("action").numpy()
        for observation in observations:
            one = TensorDict({key: torch.from_numpy(value[None]) for key, value in observation.items()}, batch_size=[1])
            single = student.actor(one).get("action")[0].numpy()
            np.testing.assert_array_equal(student(observation), single)
            np.testing.assert_array_equal(student({"state": observation["state"].tolist(),
                                                   "occupancy": observation["occupancy"].astype(np.float32)}), single)
    for occupancy in (maps, maps.astype(np.float32), maps.astype(bool), maps.astype(np.int64)):
        np.testing.assert_array_equal(student({"state": states, "occupancy": occupancy}), expected)
    np.testing.assert_array_equal(student({"state": states.astype(np.float64), "occupancy": maps}), expected)
