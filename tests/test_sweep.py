"""The sweep: its plan, finished-run detection, skipping and restarting, its lock, its errors,
with a fake runner (no training runs here; tests/test_sweep_signals.py runs real ones)."""

import csv
import errno
import importlib.util
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

import benchmarks.study.sweep as sweep_module
from amtc.runs.config import load_config, save_config
from amtc.runs.files import write_error
from amtc.runs.run_dir import RunLock, metric_columns
from benchmarks.study.conditions import preset_conditions
from benchmarks.study.runs import Job, RunReport, can_resume, run_state
from benchmarks.study.sweep import (
    SWEEP_LOCK,
    _run_locally,
    final_table,
    main,
    parse_seeds,
    plan,
    record_invocation,
    run_sweep,
)
from benchmarks.study.sweep_errors import SweepError

COMMON = ("game.teacher_steps=20", "game.student_steps=20", "network.preset=light")
BUDGET = 1000
REPO = Path(__file__).resolve().parent.parent


def write_run(job: Job, steps: list[int], config_overrides=None) -> None:
    """A run folder as ``amtc.train`` leaves it: its config and one metrics row per env-step count."""
    job.path.mkdir(parents=True, exist_ok=True)
    config = load_config(job.preset, job.overrides if config_overrides is None else config_overrides)
    save_config(config, job.path / "config.yaml")
    columns = metric_columns(config.game.n_teachers)
    with open(job.path / "metrics.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=columns)
        writer.writeheader()
        for index, step in enumerate(steps):
            writer.writerow({**{c: "" for c in columns}, "episode": 10 * (index + 1), "env_steps": step,
                             "success_rate": 0.5})


class FakeRunner:
    """Records the commands and writes a finished run, as a successful training would."""

    def __init__(self, fail=()):
        self.calls = []
        self.fail = set(fail)
        self.lock = threading.Lock()

    def __call__(self, job, command):
        with self.lock:
            self.calls.append((job.preset, job.seed, command))
        if (job.preset, job.seed) in self.fail:
            return 3
        assert not (job.path / "config.yaml").exists() or "--resume" in command
        write_run(job, [BUDGET // 2, BUDGET + 7])
        return 0


@pytest.fixture
def jobs(tmp_path):
    return plan(tmp_path / "sweep", preset_conditions(["1-teacher", "no-curriculum"]), [0, 1], COMMON, BUDGET)


def test_plan_is_seed_major_and_every_run_gets_the_same_overrides(jobs, tmp_path):
    assert [(j.preset, j.seed) for j in jobs] == [
        ("1-teacher", 0), ("no-curriculum", 0), ("1-teacher", 1), ("no-curriculum", 1)]
    job = jobs[2]
    assert job.path == tmp_path / "sweep" / "1-teacher" / "seed1"
    assert job.log == tmp_path / "sweep" / "1-teacher" / "seed1.log"
    command = job.command()
    assert command[1:7] == ["-m", "amtc.train", "--config", "1-teacher", "--out", str(job.path)]
    assert command[7:] == [*COMMON, "seed=1", f"env_steps={BUDGET}", f"episodes={BUDGET}",
                           "threads=1", "log.progress_bar=false"]
    config = load_config("1-teacher", job.overrides)
    assert (config.seed, config.env_steps, config.threads, config.game.teacher_steps) == (1, BUDGET, 1, 20)
    assert job.command(resume=True)[-2:] == ["--resume", str(job.path)]


def test_plan_refuses_keys_the_sweep_sets_and_bad_overrides(tmp_path):
    with pytest.raises(SweepError, match="env_steps"):
        plan(tmp_path, preset_conditions(["1-teacher"]), [0], ["env_steps=5"], BUDGET)
    with pytest.raises(ValueError, match="td3.nope"):
        plan(tmp_path, preset_conditions(["1-teacher"]), [0], ["td3.nope=1"], BUDGET)


def test_parse_seeds():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0,2,7") == [0, 2, 7]
    assert parse_seeds("3") == [3]
    assert parse_seeds("0-2,2,9") == [0, 1, 2, 9]
    for bad in ("a", "4-1", "", "-1"):
        with pytest.raises(SweepError):
            parse_seeds(bad)


def test_run_state_reads_the_last_metrics_row(jobs):
    new, short, done, empty = jobs
    write_run(short, [400, 900])
    write_run(done, [400, BUDGET])
    empty.path.mkdir(parents=True)
    assert run_state(new) == "new"
    assert run_state(short) == "unfinished"
    assert run_state(done) == "finished"
    assert run_state(empty) == "new"
    write_run(empty, [])
    assert run_state(empty) == "unfinished"


def test_a_folder_with_another_config_or_no_config_is_an_error(jobs):
    other = jobs[0]
    write_run(other, [BUDGET], config_overrides=[*other.overrides, "td3.lr=0.01"])
    with pytest.raises(SweepError, match="another config"):
        run_state(other)
    stray = jobs[1]
    stray.path.mkdir(parents=True)
    (stray.path / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match="not a run"):
        run_state(stray)


def test_sweep_skips_finished_runs_and_restarts_unfinished_ones_from_scratch(jobs):
    new, short, done, _ = jobs
    write_run(short, [400])
    (short.path / "checkpoints").mkdir()
    (short.path / "checkpoints" / "episode_00000010.pt").write_bytes(b"x")
    write_run(done, [BUDGET + 1])
    before = (done.path / "metrics.csv").read_bytes()
    runner = FakeRunner()
    result = run_sweep(jobs, runner, workers=2)
    assert sorted((p, s) for p, s, _ in runner.calls) == [
        ("1-teacher", 0), ("no-curriculum", 0), ("no-curriculum", 1)]
    assert all("--resume" not in command for _, _, command in runner.calls)
    assert [(j.preset, j.seed) for j in result.skipped] == [("1-teacher", 1)]
    assert len(result.succeeded) == 3 and not result.failed
    assert (done.path / "metrics.csv").read_bytes() == before
    assert not (short.path / "checkpoints").exists()
    assert all(run_state(job) == "finished" for job in jobs)
    again = FakeRunner()
    assert len(run_sweep(jobs, again, workers=2).skipped) == 4 and again.calls == []


def test_unfinished_run_with_a_checkpoint_is_resumed_when_the_trainer_can(jobs):
    short = jobs[1]
    write_run(short, [400])
    assert not can_resume(short, resume_supported=True)
    (short.path / "checkpoints").mkdir()
    (short.path / "checkpoints" / "episode_00000010.pt").write_bytes(b"x")
    assert can_resume(short, resume_supported=True) and not can_resume(short, resume_supported=False)
    runner = FakeRunner()
    run_sweep([short], runner, workers=1, resume_supported=True)
    (_, _, command), = runner.calls
    assert command[-2:] == ["--resume", str(short.path)]
    assert (short.path / "checkpoints" / "episode_00000010.pt").exists()


def test_failed_runs_are_reported_and_the_others_still_run(jobs):
    runner = FakeRunner(fail={("no-curriculum", 0)})
    result = run_sweep(jobs, runner, workers=2)
    assert [(j.preset, j.seed, code) for j, code in result.failed] == [("no-curriculum", 0, 3)]
    assert len(result.succeeded) == 3
    assert run_state(jobs[1]) == "new"


def test_after_a_run_finds_the_disk_full_the_queued_runs_are_not_started(jobs):
    class DiskFills(FakeRunner):
        def __call__(self, job, command):
            if (job.preset, job.seed) != ("no-curriculum", 0):
                return super().__call__(job, command)
            job.log.parent.mkdir(parents=True, exist_ok=True)
            job.log.write_text(f"error: cannot write {job.path}/checkpoints/episode_00000100.pt: "
                               "No space left on device\n")
            return 2

    runner = DiskFills()
    result = run_sweep(jobs, runner, workers=1)
    assert [(j.preset, j.seed) for j in result.succeeded] == [("1-teacher", 0)]
    assert [(j.preset, j.seed, code) for j, code in result.failed] == [
        ("no-curriculum", 0, 2), ("1-teacher", 1, 1), ("no-curriculum", 1, 1)]
    assert "No space left on device" in result.errors[jobs[1]]
    assert result.errors[jobs[2]].startswith("not started: an earlier run found the disk full")
    assert len(runner.calls) == 1 and [run_state(job) for job in jobs[2:]] == ["new", "new"]


def test_record_keeps_every_command_and_refuses_another_budget(tmp_path):
    base = {"commands": ["python -m benchmarks.study.sweep a"], "env_steps": BUDGET, "overrides": list(COMMON),
            "conditions": ["1-teacher"], "seeds": [0, 1]}
    record_invocation(tmp_path, base)
    merged = record_invocation(tmp_path, {**base, "commands": ["python -m benchmarks.study.sweep b"],
                                          "conditions": ["no-bc"], "seeds": [2]})
    assert merged["commands"] == ["python -m benchmarks.study.sweep a", "python -m benchmarks.study.sweep b"]
    assert merged["conditions"] == ["1-teacher", "no-bc"] and merged["seeds"] == [0, 1, 2]
    assert json.loads((tmp_path / "sweep.json").read_text()) == merged
    with pytest.raises(SweepError, match="env_steps"):
        record_invocation(tmp_path, {**base, "env_steps": BUDGET * 2})


def test_dry_run_lists_the_runs_and_their_state(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["--out", str(out), "--presets", "1-teacher", "--seeds", "0-1",
            "--env-steps", str(BUDGET), "--dry-run"]
    write_run(plan(out, preset_conditions(["1-teacher"]), [1], [], BUDGET)[0], [BUDGET])
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert lines[0].split()[0] == "new" and "seed=0" in lines[0]
    assert lines[1].split()[0] == "finished" and "seed=1" in lines[1]
    assert not (out / "sweep.json").exists()


def test_final_table_says_what_became_of_each_run_and_how_far_it_got(jobs):
    done, failed, skipped, _ = jobs
    write_run(done, [400, BUDGET + 7])
    table = final_table([RunReport(done, "ran", 2, 61.4, "node-a", ""),
                         RunReport(failed, "FAILED", 3, 5.0, "node-b", "exit 2: error: no space"),
                         RunReport(skipped, "finished before", 0, None, "", "")]).splitlines()
    assert table[0].split() == ["run", "outcome", "attempts", "time", "where", "env", "steps", "success", "error"]
    assert table[1].split() == ["1-teacher", "seed", "0", "ran", "2", "61", "s", "node-a", f"{BUDGET + 7:,}", "0.50"]
    assert table[2].split()[:8] == ["no-curriculum", "seed", "0", "FAILED", "3", "5", "s", "node-b"]
    assert table[2].endswith("exit 2: error: no space") and table[2].split()[8:10] == ["-", "-"]
    assert table[3].split()[3:7] == ["finished", "before", "0", "-"]


NEEDS_RAY = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs the [ray] extra")


@pytest.mark.parametrize("extra, message", [
    (["--address", "auto"], "--address is for --backend ray"),
    pytest.param(["--backend", "ray", "--retries", "-1"], "--retries must be >= 0", marks=NEEDS_RAY),
    pytest.param(["--backend", "ray", "--cpus-per-run", "0"], "--cpus-per-run must be positive", marks=NEEDS_RAY),
    pytest.param(["--backend", "ray", "--gpus-per-run", "-1"], "--gpus-per-run must be >= 0", marks=NEEDS_RAY),
])
def test_bad_backend_options_are_refused_before_anything_is_written(tmp_path, capsys, extra, message):
    out = tmp_path / "sweep"
    assert main(["--out", str(out), "--presets", "smoke", "--seeds", "0", *extra]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


# The sweep folder and its runs: one driver, no run removed from under its trainer ---------------


def _finished_sweep(tmp_path):
    """A sweep folder of two smoke runs that reached the budget, and the command that ran it."""
    out = tmp_path / "sweep"
    for job in plan(out, preset_conditions(["smoke"]), [0, 1], [], BUDGET):
        write_run(job, [BUDGET])
    return out, ["--out", str(out), "--presets", "smoke", "--seeds", "0-1",
                 "--env-steps", str(BUDGET), "--jobs", "1"]


def test_a_second_driver_on_a_sweep_folder_is_refused_naming_the_first_ones_pid(tmp_path, capsys):
    out, argv = _finished_sweep(tmp_path)
    out.mkdir(exist_ok=True)
    first = RunLock(out, SWEEP_LOCK)
    try:
        assert main(argv) == 2
    finally:
        first.release()
    error = capsys.readouterr().err
    assert error == (f"error: {out} is in use by another sweep driver (pid {os.getpid()}); wait for it to "
                     f"end, or stop it (kill {os.getpid()}: its runs save a checkpoint), then run this "
                     f"command again\n")
    assert not (out / "sweep.json").exists()
    assert main(argv) == 0 and (out / "sweep.json").is_file()


def test_a_run_folder_is_never_removed_while_another_process_holds_its_lock(jobs, capsys):
    """An unfinished run without a checkpoint is started over, but not while a trainer (one the
    sweep did not start: by hand, or outliving an earlier driver) writes it."""
    busy = jobs[0]
    write_run(busy, [400])
    holder = RunLock(busy.path)
    try:
        with pytest.raises(SweepError, match=f"in use by another training process \\(pid {os.getpid()}\\)"):
            run_sweep([busy], FakeRunner(), workers=1)
        out = busy.path.parent.parent
        assert main(["--out", str(out), "--presets", busy.preset, "--seeds", "0",
                     "--env-steps", str(BUDGET), *sum((["--override", o] for o in COMMON), [])]) == 2
        assert f"{busy.path} is in use by another training process" in capsys.readouterr().err
        assert (busy.path / "metrics.csv").is_file() and not (out / "sweep.json").exists()
    finally:
        holder.release()
    run_sweep([busy], FakeRunner(), workers=1)
    assert run_state(busy) == "finished" and (busy.path / "run.lock").is_file()


def test_a_run_short_of_its_newest_checkpoint_or_its_budget_is_never_done(jobs):
    """Rows lost from a finished run's metrics.csv make it unfinished (it resumes, and the trainer
    writes them back); a trainer that exits 0 short of the budget is a failed run."""
    cut = jobs[0]
    write_run(cut, [400, BUDGET])
    (cut.path / "checkpoints").mkdir()
    (cut.path / "checkpoints" / "episode_00000030.pt").write_bytes(b"x")
    assert run_state(cut) == "unfinished"

    def exits_0_short(job, command):
        write_run(job, [400])
        return 0

    result = run_sweep([jobs[1]], exits_0_short, workers=1)
    assert not result.succeeded and [code for _, code in result.failed] == [0]
    assert result.errors[jobs[1]].startswith(
        "exit 0 short of the budget: metrics.csv ends at episode 10, 400 env steps")


def test_the_local_backend_reports_the_trainers_error_line(jobs, capsys):
    def fails(job, command):
        job.log.parent.mkdir(parents=True, exist_ok=True)
        job.log.write_text("# command\nINFO something\nerror: the disk is full\n")
        return 2

    reports = _run_locally(jobs[:1], 1, False, runner=fails)
    assert reports[0].error == "exit 2: error: the disk is full"
    assert "FAILED  1-teacher seed 0: exit 2: error: the disk is full" in capsys.readouterr().out
    assert "exit 2: error: the disk is full" in final_table(reports)


# Bad input: one line, exit 2, nothing written ------------------------------------------------------


@pytest.mark.parametrize("content", [b'{"env_steps": 10', b"[1, 2]", b"\x89\xfe\x00garbage", b'{"commands": 3}'])
def test_a_damaged_sweep_json_is_a_clean_error_naming_it(tmp_path, capsys, content):
    out, argv = _finished_sweep(tmp_path)
    (out / "sweep.json").write_bytes(content)
    for extra in ([], ["--dry-run"]):
        assert main([*argv, *extra]) == 2
        error = capsys.readouterr().err
        assert error.startswith(f"error: {out / 'sweep.json'} is not") and error.count("\n") == 1, error
    assert (out / "sweep.json").read_bytes() == content and not (out / "sweep.lock").exists()


@pytest.mark.parametrize("extra, message", [
    (["--jobs", "0"], "--jobs must be >= 1, got 0"),
    (["--jobs", "-2"], "--jobs must be >= 1, got -2"),
    (["--out", "{file}"], "--out {file} is a file, not a folder"),
    (["--out", "{file}/sweep"], "cannot write {file}/sweep: Not a directory"),
])
def test_bad_options_and_outs_are_refused_before_anything_is_written(tmp_path, capsys, extra, message):
    file = tmp_path / "afile"
    file.write_text("mine")
    out = tmp_path / "sweep"
    argv = ["--out", str(out), "--presets", "smoke", "--seeds", "0", "--env-steps", str(BUDGET)]
    assert main([*argv, *(e.format(file=file) for e in extra)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"error: {message.format(file=file)}") and error.count("\n") == 1, error
    assert not out.exists() and file.read_text() == "mine"


def test_a_full_disk_is_a_clean_error(tmp_path, capsys, monkeypatch):
    out, argv = _finished_sweep(tmp_path)

    def full_disk(path, data):
        raise write_error(Path(path), OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))

    monkeypatch.setattr(sweep_module, "atomic_write_bytes", full_disk)
    assert main(argv) == 2
    assert capsys.readouterr().err == f"error: cannot write {out / 'sweep.json'}: No space left on device\n"


@pytest.mark.parametrize("content, message", [(b"\x89PNG\xff\xfe", "is not a text (UTF-8) metrics table"),
                                              (b"episode,env_steps\n1,2\n3,4,5\n", ", line 3: 3 cells, expected 2")])
def test_a_garbage_metrics_file_is_named(tmp_path, capsys, content, message):
    out, argv = _finished_sweep(tmp_path)
    metrics = out / "smoke" / "seed1" / "metrics.csv"
    metrics.write_bytes(content)
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"error: {metrics}") and message in error and error.count("\n") == 1, error
    assert not (out / "sweep.json").exists()


def test_dry_run_compares_the_budget_with_the_one_sweep_json_recorded(tmp_path, capsys):
    out, argv = _finished_sweep(tmp_path)
    assert main(argv) == 0
    capsys.readouterr()
    other = [*argv[:-4], "--env-steps", str(2 * BUDGET), "--dry-run"]
    assert main(other) == 2
    assert f"was run with env_steps={BUDGET}, this command has {2 * BUDGET}" in capsys.readouterr().err


def test_override_takes_several_key_values_and_may_be_repeated(tmp_path, capsys):
    argv = ["--out", str(tmp_path / "sweep"), "--presets", "smoke", "--seeds", "0",
            "--override", "td3.lr=0.001", "td3.tau=0.01", "--jobs", "1", "--override", "bc.weight=0.5", "--dry-run"]
    assert main(argv) == 0
    line, = capsys.readouterr().out.splitlines()
    assert "td3.lr=0.001 td3.tau=0.01 bc.weight=0.5 seed=0" in line


@pytest.mark.slow
def test_ray_option_errors_are_clean_under_python_m(tmp_path):
    """Run as ``python -m benchmarks.study.sweep`` (its module is then ``__main__``), the Ray
    backend's errors are still the driver's ``SweepError``: one line, exit 2."""
    pytest.importorskip("ray")
    out = tmp_path / "sweep"
    result = subprocess.run([sys.executable, "-m", "benchmarks.study.sweep", "--out", str(out), "--presets", "smoke",
                             "--seeds", "0", "--backend", "ray", "--retries", "-1"],
                            cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr[-3000:]
    assert result.stderr.splitlines()[-1] == "error: --retries must be >= 0, got -1"
    assert "Traceback" not in result.stderr and not out.exists()


def test_vary_runs_each_condition_once_per_value_in_a_folder_of_its_own(tmp_path, capsys):
    argv = ["--out", str(tmp_path / "sweep"), "--conditions", "1x4", "no-bc", "--seeds", "0",
            "--vary", "game.start_noise=0.1,0.5", "--dry-run"]
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    folders = [line.split("--out ")[1].split()[0] for line in lines]
    assert folders == [str(tmp_path / "sweep" / name / "seed0") for name in
                       ("1x4+start_noise=0.1", "1x4+start_noise=0.5", "no-bc+start_noise=0.1", "no-bc+start_noise=0.5")]
    assert "bc.weight=0 game.start_noise=0.5 seed=0" in lines[3]
    assert load_config("default", lines[1].split(str(tmp_path / "sweep" / "1x4+start_noise=0.5" / "seed0"))[1]
                       .split()).game.start_noise == 0.5


@pytest.mark.parametrize("vary, message", [
    ("game.start_noise", "--vary must look like KEY=V1,V2,..."),
    ("game.start_noise=0.1,0.1", "with distinct values"),
    ("game.start_noise=0.1,", "with distinct values"),
    ("game.start_noise=-1", "game.start_noise must be a finite distance >= 0"),
])
def test_a_bad_vary_is_refused_naming_it_before_anything_is_written(tmp_path, capsys, vary, message):
    out = tmp_path / "sweep"
    assert main(["--out", str(out), "--conditions", "1x4", "--seeds", "0", "--vary", vary]) == 2
    error = capsys.readouterr().err
    assert error.startswith("error: ") and message in error and error.count("\n") == 1, error
    assert not out.exists()
