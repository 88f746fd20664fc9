"""What a careless user meets: every bad value is refused before a run folder exists, paths and
disks that cannot be written give a clean ``error:`` (exit 2), and a run that fails for any
reason leaves no game worker process behind; internal errors keep their traceback."""

import errno
import os
from pathlib import Path

import pytest
import torch

import amtc.experiment.train as train_module
import amtc.runs.files as files_module
from amtc.experiment.cli import train_main as main
from amtc.experiment.train import train
from amtc.runs.config import load_config
from amtc.runs.run_dir import RunDir


@pytest.mark.parametrize("override, message", [
    ("game.n_boxes=1000", "could not place 1000 boxes"),
    ("game.box_gap=20", "gap 20.0 m"),
    ("eval.train_goals=0", "eval.train_goals must be at least 1"),
    ("network.kernels=[80,3]", "do not fit"),
    ("td3.buffer_size=1000000000", "td3.buffer_size=1000000000 needs about"),
    pytest.param("device=cuda", "CUDA is not available",
                 marks=pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available")),
])
def test_a_value_the_run_cannot_use_is_refused_before_its_folder_exists(tmp_path, capsys, override, message):
    out = tmp_path / "run"
    assert main(["--config", "smoke", "--out", str(out), override]) == 2
    error = capsys.readouterr().err
    assert error.startswith("error: ") and message in error, error
    assert not out.exists()


def _unwritable_folder(tmp_path: Path) -> Path:
    """A folder this process cannot make folders in (permission bits do not stop root: sysfs does)."""
    if os.geteuid() != 0:
        folder = tmp_path / "read-only"
        folder.mkdir()
        folder.chmod(0o555)
        return folder
    if not Path("/sys/kernel").is_dir():
        pytest.skip("no unwritable place for root here")
    return Path("/sys")


@pytest.mark.parametrize("where", ["under a file", "unwritable"])
def test_an_out_that_cannot_be_written_is_a_clean_error(tmp_path, capsys, where):
    if where == "under a file":
        (tmp_path / "afile").write_text("x")
        out = tmp_path / "afile" / "sub"
    else:
        out = _unwritable_folder(tmp_path) / "amtc-run"
    assert main(["--config", "smoke", "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"error: cannot write {out}: ") and "Traceback" not in error, error


def test_a_full_disk_stops_the_run_with_a_clean_error(tmp_path, capsys, monkeypatch):
    create_temp = files_module._create_temp

    def checkpoints_on_a_full_disk(target):
        tmp, handle = create_temp(target)
        if target.suffix != ".pt":
            return tmp, handle

        class FullDisk:
            def __enter__(self):
                return self

            def __exit__(self, *exc):
                handle.close()

            def write(self, data):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            def flush(self):
                handle.flush()

            def fileno(self):
                return handle.fileno()

        return tmp, FullDisk()

    monkeypatch.setattr(files_module, "_create_temp", checkpoints_on_a_full_disk)
    out = tmp_path / "run"
    assert main(["--config", "smoke", "episodes=1", "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert "No space left on device" in error and "checkpoints/episode_" in error, error
    assert "inline_container" not in error
    assert not [p for p in (out / "checkpoints").iterdir()]
    RunDir.open(out).close()  # the lock went with the failed run


def test_a_binary_preset_is_refused_naming_the_file(tmp_path, capsys):
    preset = tmp_path / "preset.yaml"
    preset.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    assert main(["--config", str(preset), "--out", str(tmp_path / "run")]) == 2
    assert str(preset) in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def _game_workers() -> list[int]:
    """Live child processes of this one that run game shards."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            command = (entry / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == os.getpid() and b"amtc.rollout.shards" in command:
            found.append(int(entry.name))
    return found


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.slow
def test_a_failing_run_leaves_no_worker_process_and_keeps_its_traceback(tmp_path, monkeypatch):
    seen = []

    def broken_evaluation(*args, **kwargs):
        seen.extend(_game_workers())
        raise ValueError("a bug in the evaluation")

    monkeypatch.setattr(train_module, "evaluate", broken_evaluation)
    assert not _game_workers()
    try:
        main(["--config", "smoke", "collector.processes=2", "--out", str(tmp_path / "run")])
    except ValueError as error:  # not turned into "error:", exit 2; held, as a caller up the stack would
        assert "a bug in the evaluation" in str(error)
        assert seen and not _game_workers()
    else:
        pytest.fail("the internal error was swallowed")
    RunDir.open(tmp_path / "run").close()


def test_a_new_run_takes_no_extension(tmp_path):
    with pytest.raises(ValueError, match="episodes extends a resumed run"):
        train(load_config("smoke"), tmp_path / "run", episodes=8)
    assert not (tmp_path / "run").exists()
