"""A non-editable install carries the presets: the wheel holds ``amtc/configs/*.yaml``."""

import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_the_wheel_ships_every_preset_and_every_layer(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path), str(REPO)],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    (wheel,) = tmp_path.glob("amtc-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    presets = {f"amtc/configs/{path.name}" for path in (REPO / "configs").glob("*.yaml")}
    assert presets and presets <= names, sorted(presets - names)
    for layer in ("envs", "rollout", "learning", "experiment"):
        modules = {f"amtc/{layer}/{path.name}" for path in (REPO / "amtc" / layer).glob("*.py")}
        assert modules <= names, sorted(modules - names)
