"""The run folder: never overwrites a run, one writer at a time, metrics rows survive
reopen/truncation, atomic checksummed writes, stale temp files removed."""

import errno
import io
import math
import os
import pickle
import signal
import subprocess
import sys

import pytest
import torch

import amtc.runs.files as files_module
import amtc.runs.run_dir as run_dir_module
from amtc.runs.config import load_config
from amtc.runs.files import (
    ChecksumError,
    WriteError,
    atomic_torch_save,
    atomic_torch_save_checksummed,
    atomic_write_bytes,
    verify_checksum,
)
from amtc.runs.run_dir import (
    METRIC_COLUMNS,
    TEST_COLUMNS,
    TIME_COLUMNS,
    TRIAL_COLUMNS,
    MetricsError,
    MetricsWriter,
    RunDir,
    RunExistsError,
    RunLock,
    RunLockedError,
    TrialsWriter,
    metric_columns,
)


def _config(n_teachers=2):
    return load_config("smoke", [f"game.n_teachers={n_teachers}", "game.goals_per_teacher=2"])


def _row(columns, episode, value=0.5):
    row = {c: value for c in columns}
    row["episode"] = episode
    return row


def test_metric_columns_add_one_per_teacher_after_the_mean():
    columns = metric_columns(3)
    per_teacher = [f"teacher_{i}_reward_last100" for i in range(3)]
    at = columns.index("teacher_reward_last100")
    assert columns[at + 1 : at + 4] == per_teacher
    assert [c for c in columns if c not in per_teacher] == list(METRIC_COLUMNS)


def test_create_writes_config_and_open_reads_it_back(tmp_path):
    config = _config()
    run = RunDir.create(tmp_path / "run", config)
    assert run.config_path.is_file() and run.checkpoints.is_dir() and run.tensorboard.is_dir()
    assert run.metrics.columns == metric_columns(2)
    run.close()
    reopened = RunDir.open(tmp_path / "run")
    assert reopened.config == config


def test_create_refuses_an_existing_run_and_leaves_it_untouched(tmp_path):
    path = tmp_path / "run"
    run = RunDir.create(path, _config())
    run.metrics.append(_row(run.metrics.columns, 1))
    atomic_torch_save_checksummed({"episode": 1}, run.checkpoint_path(1))
    run.close()
    before = {p.name: p.read_bytes() for p in path.iterdir() if p.is_file()}
    with pytest.raises(FileExistsError, match="--resume"):
        RunDir.create(path, load_config("smoke"))
    assert {p.name: p.read_bytes() for p in path.iterdir() if p.is_file()} == before

    only_metrics = tmp_path / "other"
    only_metrics.mkdir()
    (only_metrics / "metrics.csv").write_text("episode\n1\n")
    with pytest.raises(FileExistsError, match=str(only_metrics)):
        RunDir.create(only_metrics, _config())
    assert (only_metrics / "metrics.csv").read_text() == "episode\n1\n"
    assert not (only_metrics / "config.yaml").exists()


def test_create_accepts_an_empty_existing_folder(tmp_path):
    RunDir.create(tmp_path, _config())
    assert (tmp_path / "config.yaml").is_file()


def test_open_names_what_is_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        RunDir.open(tmp_path / "absent")
    with pytest.raises(FileNotFoundError, match="config.yaml"):
        RunDir.open(tmp_path)


def test_metrics_rows_read_back_and_header_is_written_once(tmp_path):
    run = RunDir.create(tmp_path / "run", _config())
    run.close()
    columns = run.metrics.columns
    first = _row(columns, 10, 0.1)
    first["racetrack_success_rate"] = None
    first["env_steps"] = 1234
    first["loss_bc"] = torch.tensor(0.25)
    run.metrics.append(first)

    reopened = RunDir.open(tmp_path / "run")
    reopened.metrics.append(_row(columns, 20, float("nan")))
    rows = reopened.metrics.rows()
    assert [r["episode"] for r in rows] == [10, 20]
    assert rows[0]["success_rate"] == 0.1
    assert rows[0]["env_steps"] == 1234 and isinstance(rows[0]["env_steps"], int)
    assert rows[0]["racetrack_success_rate"] is None
    assert rows[0]["loss_bc"] == 0.25
    assert math.isnan(rows[1]["success_rate"])
    text = run.metrics_path.read_text()
    assert text.count("episode,") == 1 and text.startswith(",".join(columns) + "\n")
    assert reopened.metrics.last_episode() == 20


def test_a_table_from_before_the_time_split_is_widened_and_resumes(tmp_path):
    columns = metric_columns(1)
    old = [c for c in columns if c not in TIME_COLUMNS or c == "wall_time"]
    path = tmp_path / "metrics.csv"
    path.write_text(",".join(old) + "\n" + ",".join("40" if c == "episode" else "1.5" for c in old) + "\n")
    writer = MetricsWriter(path, columns)
    writer.append(_row(columns, 80, 0.5))
    rows = writer.rows()
    assert [r["episode"] for r in rows] == [40, 80]
    assert rows[0]["update_time"] is None and rows[0]["wall_time"] == 1.5
    assert path.read_text().startswith(",".join(columns) + "\n")


def test_a_table_from_before_the_test_set_is_widened_and_its_rows_restored(tmp_path):
    """A run of an older amtc (no time split, no test set) resumes: its table gets empty cells in
    the new columns, and so does its checkpoint's copy of the rows, which is still compared."""
    columns = metric_columns(1)
    old = [c for c in columns if c not in (*TIME_COLUMNS, *TEST_COLUMNS) or c == "wall_time"]
    path = tmp_path / "metrics.csv"
    lines = [",".join(old)] + [",".join(str(e) if c == "episode" else "1.5" for c in old) for e in (40, 80)]
    path.write_text("\n".join(lines[:2]) + "\n")
    writer = MetricsWriter(path, columns)
    assert path.read_text().startswith(",".join(columns) + "\n")
    assert writer.rows()[0]["test_success_rate"] is None and writer.rows()[0]["success_rate"] == 1.5
    saved = {"columns": old, "rows": [line.split(",") for line in lines[1:]]}
    assert writer.restore(saved) == [80]
    rows = writer.rows()
    assert [r["episode"] for r in rows] == [40, 80]
    assert rows[1]["success_rate"] == 1.5 and rows[1]["test_final_distance"] is None
    with pytest.raises(MetricsError, match="missing"):
        MetricsWriter(path, [c for c in columns if c != "loss_bc"] + ["loss_bc"])  # not merely narrower


def test_trials_rows_append_whole_and_truncate_after_an_episode(tmp_path):
    writer = TrialsWriter(tmp_path / "trials.csv")
    row = dict.fromkeys(TRIAL_COLUMNS, 0)
    writer.append([{**row, "episode": 1, "trial": 0}, {**row, "episode": 1, "trial": 1}])
    writer.append([])
    writer.append([{**row, "episode": 2, "goal_x": 1.25}])
    with open(writer.path, "a") as f:
        f.write("3,12")
    with pytest.raises(ValueError, match="missing keys"):
        writer.append([{"episode": 3}])
    reopened = TrialsWriter(writer.path)
    assert [(r["episode"], r["trial"], r["goal_x"]) for r in reopened.rows()] == [(1, 0, 0), (1, 1, 0), (2, 0, 1.25)]
    reopened.truncate_after(1)
    assert [r["episode"] for r in reopened.rows()] == [1, 1]
    assert writer.path.read_text().startswith(",".join(TRIAL_COLUMNS) + "\n")


def test_metrics_rows_must_have_exactly_the_columns(tmp_path):
    writer = MetricsWriter(tmp_path / "m.csv", metric_columns(1))
    row = _row(writer.columns, 1)
    with pytest.raises(ValueError, match="unknown keys \\['bogus'\\]"):
        writer.append({**row, "bogus": 1.0})
    del row["loss_bc"]
    with pytest.raises(ValueError, match="missing keys \\['loss_bc'\\]"):
        writer.append(row)
    with pytest.raises(ValueError, match="'wall_time' must be a number"):
        writer.append({**_row(writer.columns, 1), "wall_time": "soon"})
    assert writer.rows() == []


def test_reopening_with_other_columns_is_an_error(tmp_path):
    MetricsWriter(tmp_path / "m.csv", metric_columns(1))
    with pytest.raises(ValueError, match="teacher_1_reward_last100"):
        MetricsWriter(tmp_path / "m.csv", metric_columns(2))


def test_truncate_after_drops_later_rows_and_a_torn_line(tmp_path):
    writer = MetricsWriter(tmp_path / "m.csv", metric_columns(1))
    for episode in (10, 20, 30):
        writer.append(_row(writer.columns, episode))
    with open(writer.path, "a") as f:
        f.write("40,12")
    writer.truncate_after(20)
    assert [r["episode"] for r in writer.rows()] == [10, 20]
    writer.append(_row(writer.columns, 30, 0.75))
    assert [(r["episode"], r["success_rate"]) for r in writer.rows()] == [(10, 0.5), (20, 0.5), (30, 0.75)]
    writer.truncate_after(0)
    assert writer.rows() == []
    assert writer.path.read_text() == ",".join(writer.columns) + "\n"


def test_atomic_write_keeps_the_old_file_when_replace_fails(tmp_path, monkeypatch):
    path = tmp_path / "file.bin"
    atomic_write_bytes(path, b"old")

    def failing_replace(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(run_dir_module.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk gone"):
        atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["file.bin"]


def test_atomic_torch_save_keeps_the_old_checkpoint_when_serialising_fails(tmp_path):
    path = tmp_path / "ckpt.pt"
    atomic_torch_save({"w": torch.ones(3)}, path)
    with pytest.raises((pickle.PicklingError, AttributeError, TypeError)):
        atomic_torch_save({"w": torch.zeros(3), "bad": lambda: None}, path)
    assert torch.equal(torch.load(path)["w"], torch.ones(3))
    assert os.listdir(tmp_path) == ["ckpt.pt"]


def test_checkpoint_paths_and_latest(tmp_path):
    run = RunDir.create(tmp_path / "run", _config())
    assert run.latest_checkpoint() is None
    for episode in (5, 100, 20):
        atomic_torch_save({"episode": episode}, run.checkpoint_path(episode))
    (run.checkpoints / "notes.txt").write_text("x")
    episode, path = run.latest_checkpoint()
    assert episode == 100 and torch.load(path)["episode"] == 100


def test_a_second_writer_is_refused_naming_the_holders_pid(tmp_path):
    run = RunDir.create(tmp_path / "run", _config())
    for attempt in (lambda: RunDir.open(tmp_path / "run"), lambda: RunDir.create(tmp_path / "run", _config())):
        with pytest.raises(RunLockedError, match=f"pid {os.getpid()}"):
            attempt()
    assert RunDir.open(tmp_path / "run", read_only=True).config == run.config  # readers need no lock
    run.close()
    RunDir.open(tmp_path / "run").close()


def test_two_new_runs_at_once_cannot_both_create_the_folder(tmp_path):
    """The first creator holds the lock from before its checks until it is done; the second,
    arriving between the first's checks and its config, must not write a config of its own."""
    path = tmp_path / "run"
    path.mkdir()
    first = RunLock(path)
    with pytest.raises(RunLockedError):
        RunDir.create(path, _config())
    assert not (path / "config.yaml").exists()
    first.release()
    RunDir.create(path, _config()).close()


def test_the_lock_dies_with_its_process(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from pathlib import Path; "
         "from amtc.runs.run_dir import RunLock; lock = RunLock(Path(sys.argv[1])); "
         "print('locked', flush=True); time.sleep(60)", str(tmp_path)],
        stdout=subprocess.PIPE, text=True,
    )
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(RunLockedError, match=f"pid {holder.pid}"):
        RunLock(tmp_path)
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    RunLock(tmp_path).release()


def test_leftover_checkpoints_of_another_run_are_never_mixed_with_a_new_one(tmp_path):
    path = tmp_path / "run"
    (path / "checkpoints").mkdir(parents=True)
    atomic_torch_save_checksummed({"episode": 4}, path / "checkpoints" / "episode_00000004.pt")
    before = sorted(p.name for p in (path / "checkpoints").iterdir())
    with pytest.raises(RunExistsError, match="checkpoints of an earlier run"):
        RunDir.create(path, _config())
    assert sorted(p.name for p in (path / "checkpoints").iterdir()) == before
    assert not (path / "config.yaml").exists()


def test_a_folder_whose_run_ended_before_its_first_checkpoint_can_be_started_again(tmp_path):
    path = tmp_path / "run"
    run = RunDir.create(path, _config(n_teachers=1))
    run.metrics.append(_row(run.metrics.columns, 1))
    (run.tensorboard / "events.out.tfevents.1.host").write_bytes(b"old events")
    run.close()
    again = RunDir.create(path, _config(n_teachers=2))
    assert again.metrics.rows() == [] and again.metrics.columns == metric_columns(2)
    assert RunDir.open(path, read_only=True).config == _config(n_teachers=2)
    assert not list(again.tensorboard.iterdir())
    again.close()


def test_checkpoints_are_ordered_by_episode_number_not_by_name(tmp_path):
    run = RunDir.create(tmp_path / "run", _config())
    for episode in (99_999_999, 100_000_000, 5):
        atomic_torch_save({"episode": episode}, run.checkpoint_path(episode))
    assert [episode for episode, _ in run.checkpoint_files()] == [5, 99_999_999, 100_000_000]
    assert run.latest_checkpoint()[0] == 100_000_000
    run.close()


def test_temp_files_of_interrupted_writes_are_deleted_when_the_run_is_opened(tmp_path):
    path = tmp_path / "run"
    run = RunDir.create(path, _config())
    atomic_torch_save_checksummed({"episode": 1}, run.checkpoint_path(1))
    run.close()
    stale = [run.checkpoints / ".episode_00000002.pt.k3j4h5g6.tmp",
             run.checkpoints / ".episode_00000002.pt.ab12cd34.tmp",
             run.checkpoints / "episode_00000002.pt.sha256", path / ".metrics.csv.x1y2z3w4.tmp"]
    for file in stale:
        file.write_bytes(b"x" * 1000)
    unrelated = path / ".notes.txt.tmp"
    unrelated.write_bytes(b"mine")
    RunDir.open(path).close()
    assert not any(file.exists() for file in stale)
    assert unrelated.exists()
    assert sorted(p.name for p in run.checkpoints.iterdir()) == ["episode_00000001.pt", "episode_00000001.pt.sha256"]


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_run_files_take_the_mode_the_umask_allows(tmp_path, umask):
    previous = os.umask(umask)
    try:
        atomic_write_bytes(tmp_path / "a.txt", b"x")
        atomic_torch_save_checksummed({"w": 1}, tmp_path / "b.pt")
    finally:
        os.umask(previous)
    for name in ("a.txt", "b.pt", "b.pt.sha256"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~umask, name


def test_a_checksum_catches_a_flipped_bit_and_a_missing_checksum_file(tmp_path):
    path = tmp_path / "ckpt.pt"
    atomic_torch_save_checksummed({"w": torch.arange(1000)}, path)
    verify_checksum(path)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ChecksumError, match="ckpt.pt does not match its checksum"):
        verify_checksum(path)
    (tmp_path / "ckpt.pt.sha256").unlink()
    with pytest.raises(ChecksumError, match="no readable checksum file ckpt.pt.sha256"):
        verify_checksum(path)


class _FullDisk(io.RawIOBase):
    """A temp file on a disk that fills up after ``room`` bytes."""

    def __init__(self, file, room):
        self.file, self.room = file, room

    def write(self, data):
        if len(data) > self.room:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= len(data)
        return self.file.write(data)

    def flush(self):
        self.file.flush()

    def fileno(self):
        return self.file.fileno()

    def close(self):
        self.file.close()


def test_a_full_disk_is_reported_as_such_and_keeps_the_old_file(tmp_path, monkeypatch):
    """torch reports a failed write as "enforce fail at inline_container.cc"; the error must say
    the disk is full instead, and the old checkpoint must stay."""
    path = tmp_path / "ckpt.pt"
    atomic_torch_save({"w": torch.ones(3)}, path)
    create_temp = files_module._create_temp

    def on_a_full_disk(target):
        tmp, handle = create_temp(target)
        return tmp, _FullDisk(handle, room=4096)

    monkeypatch.setattr(files_module, "_create_temp", on_a_full_disk)
    for save in (atomic_torch_save, atomic_torch_save_checksummed):
        with pytest.raises(WriteError, match=f"cannot write {path}: No space left on device"):
            save({"w": torch.zeros(100_000)}, path)
        assert torch.equal(torch.load(path)["w"], torch.ones(3))
        assert sorted(os.listdir(tmp_path)) == ["ckpt.pt"]


def test_pruning_keeps_the_newest_checkpoints_by_episode_number(tmp_path):
    from amtc.experiment.checkpoint import prune_checkpoints

    run = RunDir.create(tmp_path / "run", _config())
    for episode in (99_999_998, 99_999_999, 100_000_000):
        atomic_torch_save_checksummed({"episode": episode}, run.checkpoint_path(episode))
    prune_checkpoints(run, kept=2)
    assert [episode for episode, _ in run.checkpoint_files()] == [99_999_999, 100_000_000]
    assert not (run.checkpoints / "episode_99999998.pt.sha256").exists()
    run.close()


def test_a_finished_run_can_be_pruned_to_its_newest_checkpoint_without_opening_it(tmp_path):
    from amtc.runs.run_dir import prune_checkpoint_folder

    run = RunDir.create(tmp_path / "run", _config())
    for episode in (100, 200, 300):
        atomic_torch_save_checksummed({"episode": episode}, run.checkpoint_path(episode))
    run.close()
    folder = tmp_path / "run" / "checkpoints"
    deleted = prune_checkpoint_folder(folder, kept=1)
    assert sorted(path.name for path in deleted) == ["episode_00000100.pt", "episode_00000100.pt.sha256",
                                                     "episode_00000200.pt", "episode_00000200.pt.sha256"]
    assert sorted(path.name for path in folder.iterdir()) == ["episode_00000300.pt", "episode_00000300.pt.sha256"]
    with pytest.raises(ValueError, match="kept must be >= 1"):
        prune_checkpoint_folder(folder, kept=0)
