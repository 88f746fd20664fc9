"""The package as users get it: the presets and the pretrained students resolve from a wheel, an
editable install and a bare checkout alike, and the console commands are installed."""

import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

SHOW_PRESETS = ("import sys; sys.path[:0] = sys.argv[1:]; "
                "from amtc.runs.config import CONFIG_DIR, load_config; "
                "load_config('default'); print(CONFIG_DIR)")
"""Run with ``python -S`` (no site processing, so no editable-install finder) and the folders to
import from as arguments: prints where the presets were found."""

pytestmark = pytest.mark.slow  # subprocesses and whole runs: not in the quick lane (-m "not slow")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(REPO)],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    (built,) = out.glob("amtc-*.whl")
    return built


def presets_folder(import_from, cwd) -> Path:
    result = subprocess.run([sys.executable, "-S", "-c", SHOW_PRESETS, *map(str, import_from), *site.getsitepackages()],
                            cwd=cwd, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    return Path(result.stdout.strip().splitlines()[-1])


def test_the_wheel_ships_every_preset_and_every_layer(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    presets = {f"amtc/configs/{path.name}" for path in (REPO / "configs").glob("*.yaml")}
    assert presets and presets <= names, sorted(presets - names)
    students = {f"amtc/students/{path.name}" for path in (REPO / "amtc" / "students").iterdir()}
    assert {"amtc/students/default.pt", "amtc/students/default.yaml"} <= students <= names, sorted(students - names)
    for layer in ("envs", "rollout", "learning", "runs", "experiment"):
        modules = {f"amtc/{layer}/{path.name}" for path in (REPO / "amtc" / layer).glob("*.py")}
        assert modules <= names, sorted(modules - names)


def test_presets_resolve_from_an_installed_wheel(wheel, tmp_path):
    target = tmp_path / "installed"
    result = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                             str(wheel)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert presets_folder([target], cwd=tmp_path) == target / "amtc" / "configs"
    show_student = ("import sys; sys.path[:0] = sys.argv[1:]; from amtc.experiment.pretrained import pretrained; "
                    "print(pretrained('default').info['episode'])")
    result = subprocess.run([sys.executable, "-S", "-c", show_student, str(target), *site.getsitepackages()],
                            cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split()[-1] == "720"


def test_presets_resolve_from_a_bare_checkout(tmp_path):
    """The checkout's ``amtc/`` imported without the editable install's mapping, as ``pytest`` in
    a checkout beside a ``pip install .`` imports it: the checkout's ``configs/`` serve."""
    assert presets_folder([REPO], cwd=tmp_path) == REPO / "configs"


def test_presets_resolve_in_this_install():
    from amtc.runs.config import CONFIG_DIR

    assert (CONFIG_DIR / "default.yaml").is_file()


@pytest.mark.parametrize("command", ["amtc-train", "amtc-evaluate"])
def test_console_commands_are_installed_and_answer_help(command):
    path = shutil.which(command, path=str(Path(sys.executable).parent))
    assert path is not None, f"{command} is not installed beside {sys.executable}: pip install -e ."
    result = subprocess.run([path, "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "usage:" in result.stdout
