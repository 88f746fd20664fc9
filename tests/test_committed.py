"""The study's committed results: each finished run copied (small files only) with the command
that reproduces it, and a sweep on a fresh machine that runs only what is not committed yet,
losing nothing committed. Fake runners; no training runs here."""

import json
import shlex
import subprocess

import pytest
from study_runs import COMMIT, write_run_files, write_study_run

import benchmarks.study.committed as committed_module
from amtc.runs.config import config_to_dict, load_config, read_config
from benchmarks.study.committed import COMMAND_FILE, TRAINER_PATHS, Source, publish, read_source
from benchmarks.study.conditions import study_condition
from benchmarks.study.runs import COMMITTED, job_state
from benchmarks.study.sweep import _run_locally, committer, main, plan, run_sweep

SOURCE = Source(COMMIT, False)


class FinishingRunner:
    """Writes a finished run of each job it is given (with a checkpoint and trials), as training would."""

    def __init__(self, check=None):
        self.calls = []
        self.check = check

    def __call__(self, job, command):
        if self.check is not None:
            self.check(job)
        self.calls.append(job.condition)
        write_run_files(job.path, job.config(), 0.8, seed=job.seed)
        (job.path / "trials.csv").write_text("episode,teacher\n1,0\n")
        (job.path / "final_attempts.csv").write_text("set,case\ntrain,0\n")
        (job.path / "checkpoints").mkdir(exist_ok=True)
        (job.path / "checkpoints" / "episode_00000720.pt").write_bytes(b"weights")
        return 0


def study_jobs(tmp_path, names, seeds=(0,)):
    conditions = [study_condition(name) for name in names]
    return plan(tmp_path / "out", conditions, list(seeds), [], results=tmp_path / "results")


def test_a_finished_run_is_committed_as_it_finishes_with_the_command_that_reproduces_it(tmp_path, capsys):
    job, = study_jobs(tmp_path, ["2x2"])
    _run_locally([job], 1, False, runner=FinishingRunner(), on_finished=committer(SOURCE))
    assert f"commit  2x2 seed 0 to {job.results}" in capsys.readouterr().out
    assert sorted(p.name for p in job.results.iterdir()) == ["command.txt", "config.yaml", "final_attempts.csv",
                                                             "metrics.csv", "trials.csv"]
    for name in ("config.yaml", "metrics.csv", "trials.csv", "final_attempts.csv"):
        assert (job.results / name).read_bytes() == (job.path / name).read_bytes()
    assert read_source(job.results) == SOURCE
    command = shlex.split((job.results / COMMAND_FILE).read_text().splitlines()[-1])
    assert command[:4] == ["python", "-m", "amtc.train", "--config"] and command[5] == "--out"
    rebuilt = load_config(command[4], command[7:])
    assert config_to_dict(rebuilt) == config_to_dict(read_config(job.results / "config.yaml"))
    assert job_state(job) == COMMITTED


def test_once_committed_a_finished_run_keeps_only_its_newest_checkpoint(tmp_path, capsys):
    kept, failed = study_jobs(tmp_path, ["1x4", "no-bc"])

    def two_checkpoints(job):
        (job.path / "checkpoints").mkdir(parents=True)
        for episode in (600, 720):
            (job.path / "checkpoints" / f"episode_{episode:08d}.pt").write_bytes(b"weights")
            (job.path / "checkpoints" / f"episode_{episode:08d}.pt.sha256").write_text("sum")

    runner = FinishingRunner(check=two_checkpoints)
    failed.results.parent.mkdir(parents=True)
    failed.results.write_text("a file where the folder should go")
    _run_locally([kept, failed], 1, False, runner=runner, on_finished=committer(SOURCE))
    assert sorted(p.name for p in (kept.path / "checkpoints").iterdir()) == ["episode_00000720.pt",
                                                                             "episode_00000720.pt.sha256"]
    assert len(list((failed.path / "checkpoints").iterdir())) == 4  # not committed: everything stays
    assert "no-bc seed 0 finished, but its results were not committed" in capsys.readouterr().err


def test_on_a_fresh_machine_only_the_runs_not_committed_are_run_and_nothing_committed_is_lost(tmp_path):
    done, cut, new = study_jobs(tmp_path, ["1x4", "no-bc", "no-her"])
    write_study_run(tmp_path / "results", "1x4", 0, 0.7)
    write_study_run(tmp_path / "results", "no-bc", 0, 0.3, last_episode=400)
    before = {path: path.read_bytes() for path in (tmp_path / "results").rglob("*") if path.is_file()}
    assert not (tmp_path / "out").exists()
    assert [job_state(job) for job in (done, cut, new)] == [COMMITTED, "new", "new"]

    def committed_files_intact(job):
        assert all(path.read_bytes() == data for path, data in before.items())

    runner = FinishingRunner(check=committed_files_intact)
    result = run_sweep([done, cut, new], runner, workers=1, on_done=lambda job, code, error: publish(job, SOURCE))
    assert sorted(runner.calls) == ["no-bc", "no-her"] and result.skipped == [done]
    assert all(path.read_bytes() == data for path, data in before.items() if "1x4" in path.parts)
    assert [job_state(job) for job in (done, cut, new)] == [COMMITTED] * 3
    assert (cut.results / "metrics.csv").read_bytes() == (cut.path / "metrics.csv").read_bytes()
    assert not (done.path / "metrics.csv").exists()
    again = FinishingRunner()
    assert len(run_sweep([done, cut, new], again, workers=1).skipped) == 3 and again.calls == []


def test_a_committed_folder_with_another_config_is_refused_and_kept(tmp_path, capsys):
    folder = write_study_run(tmp_path / "results", "no-her", 0, 0.5)
    config = (folder / "config.yaml").read_text().replace("goals: 0", "goals: 2")
    (folder / "config.yaml").write_text(config)
    argv = ["--out", str(tmp_path / "out"), "--conditions", "no-her", "--seeds", "0",
            "--results", str(tmp_path / "results")]
    assert main([*argv, "--dry-run"]) == 2
    assert f"{folder} holds a run with another config" in capsys.readouterr().err
    assert (folder / "config.yaml").read_text() == config and not (tmp_path / "out").exists()


def test_a_sweep_commits_the_finished_runs_it_finds_before_it_runs_and_records_the_commit(tmp_path, capsys):
    job, = study_jobs(tmp_path, ["4x1"])
    FinishingRunner()(job, [])
    argv = ["--out", str(tmp_path / "out"), "--conditions", "4x1", "--seeds", "0",
            "--results", str(tmp_path / "results"), "--jobs", "1"]
    assert main([*argv, "--dry-run"]) == 0
    assert capsys.readouterr().out.split()[0] == "finished" and not job.results.exists()
    assert main(argv) == 0
    assert (job.results / "metrics.csv").read_bytes() == (job.path / "metrics.csv").read_bytes()
    assert not (job.results / "checkpoints").exists()
    record = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert {"git_commit", "git_dirty", "results", "conditions", "base"} <= set(record)
    assert record["conditions"] == ["4x1"] and record["condition_overrides"]["4x1"] == list(
        study_condition("4x1").overrides)
    assert f"commit  4x1 seed 0 to {job.results}" in capsys.readouterr().out
    assert main([*argv, "--dry-run"]) == 0
    assert capsys.readouterr().out.split()[0] == COMMITTED


def test_read_source_of_a_run_without_command_txt_is_unknown(tmp_path):
    assert read_source(tmp_path) == Source(None, None)
    (tmp_path / COMMAND_FILE).write_text("# commit 0123abc (dirty)\npython -m amtc.train\n")
    assert read_source(tmp_path) == Source("0123abc", True)


def test_the_trainer_fingerprint_is_equal_exactly_for_commits_with_the_same_trainer_code(tmp_path):
    def git(*arguments):
        done = subprocess.run(["git", *arguments], cwd=tmp_path, check=True, capture_output=True, text=True)
        return done.stdout.strip()

    git("init", "-q")
    assert TRAINER_PATHS == ("amtc", "configs", "pyproject.toml")
    (tmp_path / "amtc").mkdir()
    (tmp_path / "configs").mkdir()
    (tmp_path / "amtc" / "a.py").write_text("x = 1\n")
    (tmp_path / "configs" / "d.yaml").write_text("seed: 0\n")
    (tmp_path / "pyproject.toml").write_text("[project]\n")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    one = git("rev-parse", "HEAD")
    (tmp_path / "README.md").write_text("docs\n")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "docs only")
    docs = git("rev-parse", "HEAD")
    (tmp_path / "configs" / "d.yaml").write_text("seed: 1\n")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "a preset")
    preset = git("rev-parse", "HEAD")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(committed_module, "REPO", tmp_path)
        first, second, third = (committed_module.trainer_fingerprint(c) for c in (one, docs, preset))
        assert first == second != third and len(first) == 40
        assert committed_module.trainer_fingerprint("0" * 40) is None
        assert committed_module.trainer_fingerprint("--help") is None
        source = committed_module.git_source()
    assert source == Source(preset, False, third)
    job, = study_jobs(tmp_path, ["1x4"])
    job.results.mkdir(parents=True)
    (job.results / COMMAND_FILE).write_text(committed_module.command_text(job, source))
    assert read_source(job.results) == source
