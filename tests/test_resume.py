"""Checkpoints and exact resume: SIGKILL and SIGINT mid-run, corrupt and missing checkpoints."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from amtc.experiment.config import load_config
from amtc.experiment.run_dir import metric_columns
from amtc.experiment.cli import train_main as main
from amtc.experiment.train import train

REPO = Path(__file__).resolve().parent.parent
OVERRIDES = ["episodes=6"]
DETERMINISTIC = [c for c in metric_columns(1) if c != "wall_time"]


def rows(path):
    with open(path / "metrics.csv", newline="") as file:
        return [{k: row[k] for k in DETERMINISTIC} for row in csv.DictReader(file)]


def start_run(out, *overrides):
    return subprocess.Popen(
        [sys.executable, "-m", "amtc.train", "--config", "smoke", "--out", str(out), *OVERRIDES, *overrides],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )


def wait_for_checkpoint(out, episode, process, timeout=240):
    target = out / "checkpoints" / f"episode_{episode:08d}.pt"
    deadline = time.monotonic() + timeout
    while not target.exists():
        assert process.poll() is None, "the run ended before the checkpoint appeared"
        assert time.monotonic() < deadline, "no checkpoint in time"
        time.sleep(0.02)


def resume(out):
    result = subprocess.run([sys.executable, "-m", "amtc.train", "--resume", str(out)],
                            cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "whole"
    _, finished = train(load_config("smoke", OVERRIDES), out)
    assert finished
    return rows(out)


def test_sigkill_after_a_checkpoint_then_resume_gives_the_same_metrics(uninterrupted, tmp_path):
    out = tmp_path / "killed"
    process = start_run(out)
    wait_for_checkpoint(out, 2, process)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert len(rows(out)) < len(uninterrupted)
    resume(out)
    assert rows(out) == uninterrupted
    events = EventAccumulator(str(out / "tensorboard"))
    events.Reload()
    steps = [event.step for event in events.Scalars("success_rate")]
    assert steps == [int(row["episode"]) for row in uninterrupted]


@pytest.mark.parametrize("processes", [1, 2])
def test_sigint_saves_a_checkpoint_and_exits_cleanly_then_resumes_exactly(uninterrupted, tmp_path, processes):
    """With the games in two processes, Ctrl-C (which reaches the worker too) still saves them all,
    and the run gives the metrics of the one-process run."""
    out = tmp_path / "interrupted"
    process = start_run(out, f"collector.processes={processes}")
    wait_for_checkpoint(out, 1, process)
    os.killpg(process.pid, signal.SIGINT)  # as Ctrl-C does: to the whole process group
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130
    assert "Traceback" not in stderr and "--resume" in stderr
    resume(out)
    assert rows(out) == uninterrupted


def test_resume_refuses_a_corrupt_checkpoint_and_keeps_it(tmp_path, capsys):
    out = tmp_path / "run"
    train(load_config("smoke", ["episodes=1"]), out)
    newest = max((out / "checkpoints").glob("episode_*.pt"))
    newest.write_bytes(b"not a checkpoint")
    metrics = (out / "metrics.csv").read_bytes()
    assert main(["--resume", str(out)]) == 2
    assert "corrupt" in capsys.readouterr().err
    assert newest.read_bytes() == b"not a checkpoint"
    assert (out / "metrics.csv").read_bytes() == metrics


def test_resume_without_a_checkpoint_or_run_is_an_error(tmp_path, capsys):
    out = tmp_path / "run"
    train(load_config("smoke", ["episodes=1"]), out)
    for checkpoint in (out / "checkpoints").glob("*.pt"):
        checkpoint.unlink()
    assert main(["--resume", str(out)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert main(["--resume", str(tmp_path / "nothing")]) == 2
    assert "not found" in capsys.readouterr().err


def test_resume_refuses_a_config_of_another_version(tmp_path, capsys):
    out = tmp_path / "run"
    train(load_config("smoke", ["episodes=1"]), out)
    config = yaml.safe_load((out / "config.yaml").read_text())
    config["version"] = 99
    (out / "config.yaml").write_text(yaml.safe_dump(config))
    assert main(["--resume", str(out)]) == 2
    assert "version" in capsys.readouterr().err


def test_resume_takes_no_overrides(tmp_path, capsys):
    assert main(["--resume", str(tmp_path), "td3.lr=1.0"]) == 2
    assert "--resume takes only the run folder" in capsys.readouterr().err
    assert not os.listdir(tmp_path)
