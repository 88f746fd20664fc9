"""A user's mistake on the command line gets exactly one ``error: ...`` line and exit 2: no
simulator banner before it, no traceback; Ctrl-C before training starts is a stop, not a crash;
values that do not apply to the run's world or curriculum are refused, not recorded and ignored."""

import subprocess
import sys
from pathlib import Path

import pytest

import amtc.experiment.train as train_module
from amtc.experiment.cli import INTERRUPTED, evaluate_main, train_main
from amtc.runs.config import load_config
from amtc.runs.sections import ConfigError

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_a_config_error_after_the_simulator_loads_prints_only_the_error_line(tmp_path):
    """game.n_boxes=1000 is refused once the arena is built, after PyBullet's import (which prints
    its build time to stderr)."""
    out = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-m", "amtc.train", "--config", "smoke", "game.n_boxes=1000", "--out", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "could not place 1000 boxes" in lines[0], lines
    assert not out.exists()


@pytest.mark.parametrize("module", ["amtc.envs.world", "amtc.envs.point_maze"])
@pytest.mark.slow
def test_building_a_world_prints_nothing(module):
    if module == "amtc.envs.point_maze":
        pytest.importorskip("gymnasium_robotics")
    code = (f"import {module} as m\n"
            "world = m.CarWorld(seed=0) if hasattr(m, 'CarWorld') else m.PointMazeWorld(seed=0)\n"
            "world.reset(seed=0)\nworld.close()\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (result.stdout, result.stderr) == ("", "")


def test_a_maze_run_without_the_maze_extra_is_one_error_line(tmp_path, capsys, monkeypatch):
    for name in [name for name in sys.modules if name.startswith("gymnasium_robotics.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "gymnasium_robotics", None)  # import gymnasium_robotics fails
    out = tmp_path / "run"
    assert train_main(["--config", "maze", "episodes=1", "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("error: PointMaze needs Gymnasium-Robotics") and 'pip install -e ".[maze]"' in error
    assert error.count("\n") == 1, error
    assert not out.exists()


@pytest.mark.parametrize("resume", [False, True])
def test_ctrl_c_before_training_starts_is_a_stop_not_a_traceback(tmp_path, capsys, monkeypatch, resume):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "train", interrupted)
    argv = ["--resume", str(tmp_path / "run")] if resume else ["--config", "smoke", "--out", str(tmp_path / "run")]
    assert train_main(argv) == INTERRUPTED == 130
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error
    assert ("--resume" in error) == resume, error


def test_ctrl_c_during_an_evaluation_is_a_stop(tmp_path, capsys, monkeypatch):
    import amtc.experiment.builders as builders

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(builders, "evaluate", interrupted)
    assert evaluate_main(["--pretrained", "default"]) == 130
    assert capsys.readouterr().err == "stopped\n"


@pytest.fixture(scope="module")
def maze_run(tmp_path_factory):
    pytest.importorskip("gymnasium_robotics")
    out = tmp_path_factory.mktemp("runs") / "maze"
    overrides = ["episodes=1", "game.teacher_steps=10", "game.student_steps=10", "collector.num_envs=1",
                 "collector.warmup_episodes=1", "td3.buffer_size=2000", "eval.train_goals=2", "eval.test_goals=2",
                 "eval.max_steps=10", "log.progress_bar=false"]
    assert train_main(["--config", "maze", "--out", str(out), *overrides]) == 0
    return out


@pytest.mark.slow
def test_a_layout_file_for_a_maze_run_is_one_error_line(maze_run, tmp_path, capsys):
    layout = tmp_path / "boxes.yaml"
    layout.write_text("- {x: 3, y: 3, size_x: 1, size_y: 1}\n")
    capsys.readouterr()
    assert evaluate_main([str(maze_run), "--layout", str(layout)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("error: --layout is an obstacle file for the car world") and "point_maze" in error
    assert error.count("\n") == 1, error


@pytest.mark.parametrize("overrides, message", [
    (["game.maze=Large"], "game.maze (Large) is the point_maze world's; the car world has no maze"),
    (["game.curriculum=none", "bc.weight=0", "her.traces=false", "game.start_noise=0.5"],
     "game.start_noise (0.5) must be 0 when game.curriculum is none"),
])
def test_a_value_that_does_not_apply_is_refused_not_recorded(overrides, message):
    with pytest.raises(ConfigError) as raised:
        load_config("smoke", overrides=overrides)
    assert message in str(raised.value)


def test_values_that_do_apply_still_load():
    assert load_config("maze", overrides=["game.maze=Medium"]).game.maze == "Medium"
    assert load_config("smoke", overrides=["game.curriculum=random", "bc.target=trace",
                                           "game.start_noise=0.5"]).game.start_noise == 0.5
