"""A world of one's own from the command line, as a user brings it: docs/world.md's example as an
installed plugin (an ``amtc.worlds`` entry point) and as a plain file (``--import``), trained past
the first updates in two processes and evaluated from its run folder; the mistakes on the way get
one line each."""

import csv
import re
import subprocess
import sys
from pathlib import Path

import pytest

import amtc.experiment.train as train_module
from amtc.envs import worlds
from amtc.experiment.cli import train_main
from amtc.runs.config import load_config, read_config
from amtc.runs.sections import ConfigError

pytestmark = pytest.mark.slow  # subprocesses and whole runs: not in the quick lane (-m "not slow")

REPO = Path(__file__).resolve().parent.parent
PAGE = REPO / "docs" / "world.md"
SHORT_RUN = ["--config", "world-template", "game.world=floor", "game.success_radius=0.3", "episodes=4",
             "game.teacher_steps=20", "game.student_steps=30", "collector.num_envs=2", "collector.processes=2",
             "collector.warmup_episodes=1", "td3.batch_size=16", "td3.buffer_size=2000", "eval.every_episodes=2",
             "eval.train_goals=4", "eval.test_goals=2", "eval.max_steps=30", "log.progress_bar=false"]


def example_module() -> str:
    """The page's example world, as the module a user would save it as (without the line that
    plays it)."""
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
    code = next(block for block in blocks if "register_world(" in block)
    return "\n".join(line for line in code.splitlines() if not line.startswith("game = ")) + "\n"


@pytest.fixture(scope="module")
def plugin(tmp_path_factory) -> Path:
    """A folder that holds the example as an installed distribution with an ``amtc.worlds`` entry
    point, as ``pip install`` of a package declaring ``[project.entry-points."amtc.worlds"]`` leaves it."""
    folder = tmp_path_factory.mktemp("site")
    (folder / "floor_world.py").write_text(example_module())
    info = folder / "floor_world-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: floor-world\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[amtc.worlds]\nfloor = floor_world\n")
    return folder


def run(args: list[str], pythonpath: Path | None = None, cwd: Path = REPO) -> subprocess.CompletedProcess:
    env = None
    if pythonpath is not None:
        import os

        env = {**os.environ, "PYTHONPATH": f"{pythonpath}{os.pathsep}{REPO}"}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def gradient_steps(run_dir: Path) -> int:
    with open(run_dir / "metrics.csv", newline="") as file:
        return int(list(csv.DictReader(file))[-1]["gradient_steps"])


def test_an_installed_plugin_world_trains_in_two_processes_and_evaluates(plugin, tmp_path):
    help_text = run(["-m", "amtc.train", "--help"], plugin).stdout
    assert re.search(r"worlds \(game.world\): car, point_maze, floor", help_text), help_text[:600]
    out = tmp_path / "floor"
    trained = run(["-m", "amtc.train", *SHORT_RUN, "--out", str(out)], plugin)
    assert trained.returncode == 0, trained.stderr[-3000:]
    assert gradient_steps(out) > 0
    evaluated = run(["-m", "amtc.evaluate", str(out)], plugin)
    assert evaluated.returncode == 0, evaluated.stderr[-3000:]
    assert "| held-out | 4 |" in evaluated.stdout
    checked = run(["-m", "amtc.envs.check", "floor"], plugin)
    assert checked.returncode == 0, checked.stdout + checked.stderr


def test_a_world_in_a_plain_file_trains_with_import_and_its_run_remembers_it(tmp_path):
    module = tmp_path / "my_floor.py"
    module.write_text(example_module())
    out = tmp_path / "floor"
    trained = run(["-m", "amtc.train", "--import", str(module), *SHORT_RUN, "--out", str(out)])
    assert trained.returncode == 0, trained.stderr[-3000:]
    assert gradient_steps(out) > 0
    assert f"- {module}" in (out / "config.yaml").read_text()
    evaluated = run(["-m", "amtc.evaluate", str(out)])  # no --import: the run's config names the file
    assert evaluated.returncode == 0, evaluated.stderr[-3000:]


def test_a_world_module_that_cannot_be_imported_is_one_error_line(tmp_path):
    missing = run(["-m", "amtc.train", "--import", "no_such_world_module", *SHORT_RUN, "--out", str(tmp_path / "a")])
    assert missing.returncode == 2 and missing.stdout == ""
    assert missing.stderr.startswith("error: --import no_such_world_module: ") and missing.stderr.count("\n") == 1
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('my bug')\n")
    failed = run(["-m", "amtc.evaluate", "--import", str(broken), str(tmp_path)])
    assert failed.returncode == 2 and "RuntimeError: my bug" in failed.stderr and failed.stderr.count("\n") == 1


def test_an_unknown_world_says_how_a_world_of_ones_own_is_seen():
    with pytest.raises(ConfigError) as raised:
        load_config("world-template", ["game.world=unicycle"])
    message = str(raised.value)
    assert "got 'unicycle'" in message and "--import MODULE" in message and "'amtc.worlds' entry point" in message


def test_car_only_settings_are_refused_in_one_line_naming_the_world():
    with pytest.raises(ConfigError) as raised:
        load_config("default", ["game.world=point_maze"])
    message = str(raised.value)
    for key in ("game.layout=empty", "eval.racetrack_goals=20", "network.car_frame=true"):
        assert key in message, message
    assert message.startswith("game.world is point_maze") and "--config world-template" in message
    assert load_config("world-template", ["game.world=point_maze"]).game.world == "point_maze"


@pytest.fixture
def script_world():
    """The example registered as a script registers it: by exec, not from an importable module."""
    namespace: dict = {}
    exec(compile(example_module(), "my_script.py", "exec"), namespace)
    yield
    worlds._REGISTERED.pop("floor", None)


def test_a_script_s_world_in_two_processes_is_refused_saying_how_to_fix_it(script_world, tmp_path, capsys):
    assert train_main([*SHORT_RUN, "--out", str(tmp_path / "run")]) == 2
    error = capsys.readouterr().err
    assert "registered in a script" in error and "--import MODULE" in error and error.count("\n") == 1, error
    assert not (tmp_path / "run").exists()


def test_a_world_registered_by_a_module_is_recorded_in_the_run(tmp_path, monkeypatch):
    module = tmp_path / "module_floor.py"
    module.write_text(example_module())
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    importlib.import_module("module_floor")  # the Python route: the user's module registers the world
    try:
        config = load_config("world-template", [*SHORT_RUN[2:], "collector.processes=1", "episodes=1"])
        out, finished = train_module.train(config, tmp_path / "run")
        assert finished and read_config(out / "config.yaml").imports == ("module_floor",)
    finally:
        worlds._REGISTERED.pop("floor", None)
        sys.modules.pop("module_floor", None)
