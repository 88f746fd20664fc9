"""Checkpoints and exact resume: SIGKILL, SIGINT, SIGTERM and SIGHUP mid-run, one writer at a
time, finished and extended runs, corrupt and missing checkpoints, edited configs, lost and
damaged metrics rows."""

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from amtc.experiment.checkpoint import load_checkpoint
from amtc.experiment.cli import train_main as main
from amtc.experiment.train import train
from amtc.runs.config import load_config
from amtc.runs.files import atomic_torch_save_checksummed
from amtc.runs.run_dir import HARD_COLUMNS, TEST_COLUMNS, TIME_COLUMNS, RunDir, metric_columns

pytestmark = pytest.mark.slow  # subprocesses and whole runs: not in the quick lane (-m "not slow")

REPO = Path(__file__).resolve().parent.parent
OVERRIDES = ["episodes=6"]
DETERMINISTIC = [c for c in metric_columns(1) if c not in TIME_COLUMNS]


def rows(path):
    with open(path / "metrics.csv", newline="") as file:
        return [{k: row[k] for k in DETERMINISTIC} for row in csv.DictReader(file)]


def trials(path):
    """trials.csv's lines (it has no time column: a resumed run must write it to the byte)."""
    return (path / "trials.csv").read_text().splitlines()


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


def resume(out, *extension):
    result = subprocess.run([sys.executable, "-m", "amtc.train", "--resume", str(out), *extension],
                            cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stderr


def folder_bytes(out):
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def whole_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "whole"
    _, finished = train(load_config("smoke", OVERRIDES), out)
    assert finished
    return out


@pytest.fixture(scope="module")
def uninterrupted(whole_run):
    return rows(whole_run)


@pytest.fixture(scope="module")
def uninterrupted_trials(whole_run):
    return trials(whole_run)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "short"
    train(load_config("smoke", ["episodes=1"]), out)
    return out


@pytest.fixture
def short_copy(short_run, tmp_path):
    """A copy of a finished one-episode run, for a test to damage."""
    return Path(shutil.copytree(short_run, tmp_path / "run"))


def test_sigkill_after_a_checkpoint_then_resume_gives_the_same_metrics(uninterrupted, uninterrupted_trials,
                                                                       tmp_path, capsys):
    """A second process on the folder is refused while the first runs (naming its pid); once the
    first is killed, the lock is gone with it and the run resumes exactly."""
    out = tmp_path / "killed"
    process = start_run(out)
    wait_for_checkpoint(out, 2, process)
    assert main(["--resume", str(out)]) == 2
    assert f"in use by another training process (pid {process.pid})" in capsys.readouterr().err
    assert main(["--config", "smoke", "--out", str(out)]) == 2
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert len(rows(out)) < len(uninterrupted)
    resume(out)
    assert rows(out) == uninterrupted
    assert trials(out) == uninterrupted_trials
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


def test_resuming_a_finished_run_changes_nothing(whole_run, capsys):
    """Also what a SIGKILL between the final checkpoint and the exit leaves: the final
    checkpoint records that the run finished."""
    before = folder_bytes(whole_run)
    assert main(["--resume", str(whole_run)]) == 0
    assert folder_bytes(whole_run) == before


def test_a_corrupt_newest_checkpoint_falls_back_to_the_one_before(uninterrupted, uninterrupted_trials, tmp_path):
    """A finished 4-episode run, its newest checkpoint torn in half, extended to 6 episodes: it
    continues from the older checkpoint and gives the metrics and trials of the uninterrupted
    6-episode run (the trials of the episodes after the older checkpoint dropped and written again)."""
    out = tmp_path / "run"
    train(load_config("smoke", ["episodes=4"]), out)
    written = trials(out)
    (_, older), (_, newest) = sorted((int(p.stem.split("_")[1]), p) for p in (out / "checkpoints").glob("*.pt"))
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    log = resume(out, "episodes=6")
    assert f"skipping checkpoint {newest}" in log and older.name in log
    assert rows(out) == uninterrupted
    assert trials(out) == uninterrupted_trials and written == uninterrupted_trials[: len(written)]
    assert (newest.parent / (newest.name + ".corrupt")).is_file()
    assert yaml.safe_load((out / "config.yaml").read_text())["episodes"] == 6


def test_resume_refuses_corrupt_checkpoints_and_keeps_them(short_copy, capsys):
    out = short_copy
    for checkpoint in (out / "checkpoints").glob("episode_*.pt"):
        checkpoint.write_bytes(b"not a checkpoint")
    before = folder_bytes(out)
    assert main(["--resume", str(out)]) == 2
    assert "no intact checkpoint" in capsys.readouterr().err
    assert folder_bytes(out) == before


def test_a_run_without_a_checkpoint_can_be_started_again(short_copy, tmp_path, capsys):
    """What a failure (or SIGKILL) before the first checkpoint leaves: resume says how to start
    again, and the same command does."""
    out = short_copy
    for checkpoint in (out / "checkpoints").iterdir():
        checkpoint.unlink()
    assert main(["--resume", str(out)]) == 2
    assert "holds no checkpoint" in capsys.readouterr().err
    assert main(["--config", "smoke", "episodes=1", "--out", str(out)]) == 0
    assert [row["episode"] for row in rows(out)] == ["1"]
    assert main(["--resume", str(tmp_path / "nothing")]) == 2
    assert "not found" in capsys.readouterr().err


def test_resume_refuses_an_edited_config_naming_the_keys(short_copy, capsys):
    out = short_copy
    saved = yaml.safe_load((out / "config.yaml").read_text())
    for edits in ({"seed": 7}, {"td3.lr": 0.001}, {"td3.buffer_size": 500},
                  {"game.curriculum": "none", "bc.weight": 0.0}):
        edited = yaml.safe_load((out / "config.yaml").read_text())
        for key, value in edits.items():
            section, _, name = key.rpartition(".")
            (edited[section] if section else edited)[name] = value
        (out / "config.yaml").write_text(yaml.safe_dump(edited))
        before = folder_bytes(out)
        assert main(["--resume", str(out)]) == 2
        error = capsys.readouterr().err
        assert all(f"{key} (" in error for key in edits) and "Traceback" not in error, error
        assert folder_bytes(out) == before
        (out / "config.yaml").write_text(yaml.safe_dump(saved))
    (out / "config.yaml").write_text(yaml.safe_dump({**saved, "episodes": 2}))  # the one edit allowed
    assert main(["--resume", str(out)]) == 0
    assert int(rows(out)[-1]["episode"]) >= 2


def test_resume_refuses_a_config_of_another_version(short_copy, capsys):
    out = short_copy
    config = yaml.safe_load((out / "config.yaml").read_text())
    config["version"] = 99
    (out / "config.yaml").write_text(yaml.safe_dump(config))
    assert main(["--resume", str(out)]) == 2
    assert "version" in capsys.readouterr().err


def test_resume_takes_no_overrides_but_episodes(tmp_path, capsys):
    for overrides in (["td3.lr=1.0"], ["episodes=8", "seed=1"], ["episodes=many"]):
        assert main(["--resume", str(tmp_path), *overrides]) == 2
        assert "--resume takes the run folder and at most episodes=N" in capsys.readouterr().err
    assert not os.listdir(tmp_path)


def test_an_extension_must_extend(whole_run, capsys):
    before = folder_bytes(whole_run)
    assert main(["--resume", str(whole_run), "episodes=3"]) == 2
    assert "episodes=3 does not extend the run" in capsys.readouterr().err
    assert folder_bytes(whole_run) == before


def test_sigterm_saves_a_checkpoint_and_exits_as_sigint_does(tmp_path):
    """What Slurm, Kubernetes, systemd and ``docker stop`` send stops the run at a clean point
    with a checkpoint, ready to resume, also when it reaches the game worker processes too (sent
    to the process group, as a scheduler's time limit is). (SIGHUP does the same:
    tests/test_sweep_signals.py.)"""
    out = tmp_path / "stopped"
    process = start_run(out, "episodes=50", "collector.processes=2")
    try:
        wait_for_checkpoint(out, 1, process)
        os.killpg(process.pid, signal.SIGTERM)
        _, stderr = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 130, stderr[-3000:]
    assert "interrupt received (SIGTERM)" in stderr and "Traceback" not in stderr
    assert f"continue with: python -m amtc.train --resume {out}" in stderr
    run = RunDir.open(out)  # the lock went with the process
    try:
        assert not load_checkpoint(run).finished
    finally:
        run.close()


@pytest.fixture(scope="module")
def budget_run(tmp_path_factory):
    """A run that ends on its env-step budget, as a sweep's does, in a batch that ends no
    episode: 576 env steps, the last episode ended at 512."""
    out = tmp_path_factory.mktemp("runs") / "budget"
    _, finished = train(load_config("smoke", ["episodes=540", "env_steps=540"]), out)
    assert finished
    return out


def test_a_run_ending_on_its_env_step_budget_has_one_row_per_episode(budget_run):
    """The final evaluation, at the episode of the one before, replaces that row."""
    table = rows(budget_run)
    episodes = [row["episode"] for row in table]
    assert len(set(episodes)) == len(episodes) >= 2, episodes
    assert int(table[-1]["env_steps"]) >= 540


def test_lost_metrics_rows_are_written_back_from_the_checkpoint(budget_run, short_run, uninterrupted,
                                                                 tmp_path, capsys):
    """A finished run whose metrics.csv lost its last rows, and a run whose file lost rows before
    its checkpoint then resumed and extended: each gets back the rows its checkpoint holds."""
    finished = Path(shutil.copytree(budget_run, tmp_path / "finished"))
    whole = (finished / "metrics.csv").read_bytes()
    (finished / "metrics.csv").write_bytes(b"".join(whole.splitlines(keepends=True)[:2]))
    assert main(["--resume", str(finished)]) == 0
    assert "lacked the rows of episode(s) 2: written back from checkpoint" in capsys.readouterr().err
    assert (finished / "metrics.csv").read_bytes() == whole

    extended = Path(shutil.copytree(short_run, tmp_path / "extended"))
    (extended / "metrics.csv").unlink()
    assert main(["--resume", str(extended), "episodes=2"]) == 0
    assert "lacked the rows of episode(s) 1: written back" in capsys.readouterr().err
    table = rows(extended)
    assert all(table[-1][column] != "" for column in HARD_COLUMNS)  # the extended run's end: the harder set

    def without_hard(part):
        return [{k: v for k, v in row.items() if k not in HARD_COLUMNS} for row in part]

    assert len(table) >= 2 and without_hard(table) == without_hard(uninterrupted[: len(table)])


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\xff\xfe", b"episode,env_steps\n1,2\n3,4,5\n"])
def test_a_garbage_metrics_file_is_a_clean_error_on_resume(short_copy, capsys, content):
    (short_copy / "metrics.csv").write_bytes(content)
    before = folder_bytes(short_copy)
    assert main(["--resume", str(short_copy)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"error: {short_copy / 'metrics.csv'}") and error.count("\n") == 1, error
    assert folder_bytes(short_copy) == before


def test_a_run_from_before_the_test_set_and_trials_log_resumes(short_copy):
    """A run folder of an older amtc (no test keys in its config or checkpoint, no test columns,
    no trials.csv, no trial log in its checkpoint) resumes and extends: its table is widened, the
    test set is evaluated from then on, and trials.csv starts with the episodes still to come."""
    out = short_copy
    config = yaml.safe_load((out / "config.yaml").read_text())
    test_keys = ("test_goals", "test_racetrack_goals", "test_seed")
    config["eval"] = {k: v for k, v in config["eval"].items() if k not in test_keys}
    (out / "config.yaml").write_text(yaml.safe_dump(config))
    with open(out / "metrics.csv", newline="") as file:
        table = list(csv.reader(file))
    keep = [i for i, column in enumerate(table[0]) if column not in TEST_COLUMNS]
    (out / "metrics.csv").write_text("".join(",".join(line[i] for i in keep) + "\n" for line in table))
    for path in (out / "checkpoints").glob("episode_*.pt"):
        data = torch.load(path, weights_only=False)
        del data["trial_log"]
        data["config"]["eval"] = config["eval"]
        data["metrics"] = {"columns": [table[0][i] for i in keep],
                           "rows": [[line[i] for i in keep] for line in data["metrics"]["rows"]]}
        atomic_torch_save_checksummed(data, path)
    (out / "trials.csv").unlink()
    resume(out, "episodes=2")
    with open(out / "metrics.csv", newline="") as file:
        widened = list(csv.DictReader(file))
    assert list(widened[0]) == metric_columns(1)
    assert widened[0]["episode"] == "1" and widened[0]["test_success_rate"] == ""
    assert int(widened[-1]["episode"]) >= 2 and widened[-1]["test_success_rate"] != ""
    later = [line.split(",")[0] for line in trials(out)[1:]]
    assert later and all(int(episode) >= 2 for episode in later)
