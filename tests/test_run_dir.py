"""The run folder: never overwrites a run, metrics rows survive reopen/truncation, atomic writes."""

import math
import os

import pytest
import torch

import amtc.experiment.run_dir as run_dir_module
from amtc.experiment.config import load_config
from amtc.experiment.run_dir import METRIC_COLUMNS, MetricsWriter, RunDir, metric_columns
from amtc.experiment.files import atomic_torch_save, atomic_write_bytes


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
    reopened = RunDir.open(tmp_path / "run")
    assert reopened.config == config


def test_create_refuses_an_existing_run_and_leaves_it_untouched(tmp_path):
    path = tmp_path / "run"
    run = RunDir.create(path, _config())
    run.metrics.append(_row(run.metrics.columns, 1))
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
    with pytest.raises(Exception):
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
