"""The sweep on a local Ray instance: real smoke runs as Ray tasks, a run's trainer and another
run's Ray worker killed mid-run and retried from their checkpoints (their logs free of the
resource tracker's warning), a run that always fails."""

import contextlib
import csv
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from amtc.runs.run_dir import LOCK_FILE, TIME_COLUMNS, metric_columns  # noqa: E402
from benchmarks.study.conditions import preset_conditions  # noqa: E402
from benchmarks.study.ray_backend import RayOptions, placement_warnings, run_sweep_ray  # noqa: E402
from benchmarks.study.runs import run_state  # noqa: E402
from benchmarks.study.sweep import main, plan  # noqa: E402

pytestmark = pytest.mark.slow  # subprocesses and whole runs: not in the quick lane (-m "not slow")

BUDGET = 900
"""Four smoke episodes, a checkpoint after each: room to kill a run between its first and last."""
SEEDS = (0, 1)
DETERMINISTIC = [c for c in metric_columns(1) if c not in TIME_COLUMNS]
REPO = Path(__file__).resolve().parent.parent


def rows(run):
    with open(run / "metrics.csv", newline="") as file:
        return [{k: row[k] for k in DETERMINISTIC} for row in csv.DictReader(file)]


@pytest.fixture(scope="module", autouse=True)
def ray_instance():
    """One local Ray instance for the module; the sweep joins it rather than starting its own."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """A 2-run smoke sweep run through the command line, never interrupted: its output and metrics."""
    out = tmp_path_factory.mktemp("sweeps") / "uninterrupted"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["--out", str(out), "--presets", "smoke", "--seeds", "0-1",
                     "--env-steps", str(BUDGET), "--backend", "ray"])
    assert code == 0, stdout.getvalue()
    return out, stdout.getvalue(), {seed: rows(out / "smoke" / f"seed{seed}") for seed in SEEDS}


def test_the_command_line_sweep_runs_every_run_as_a_ray_task(uninterrupted):
    out, output, metrics = uninterrupted
    lines = output.splitlines()
    for seed in SEEDS:
        assert any(line.startswith(f"start   smoke seed {seed} on ") for line in lines)
        assert any(line.startswith(f"end     smoke seed {seed} in ") for line in lines)
        assert int(metrics[seed][-1]["env_steps"]) >= BUDGET
    table = lines[lines.index(next(line for line in lines if line.startswith("run "))):]
    assert [line.split()[:5] for line in table[1:]] == [["smoke", "seed", str(seed), "ran", "1"] for seed in SEEDS]
    record = json.loads((out / "sweep.json").read_text())
    assert record["backend"] == "ray" and record["ray"]["retries"] == 2
    assert metrics[0] != metrics[1]


def test_killed_runs_are_retried_from_their_checkpoints_and_give_the_uninterrupted_metrics(
        uninterrupted, tmp_path):
    """Seed 0 loses its Ray worker (its trainer dies with it), seed 1 its trainer, both after their
    first checkpoint; the sweep resumes both and ends with the metrics of the uninterrupted one."""
    _, _, reference = uninterrupted
    jobs = plan(tmp_path / "killed", preset_conditions(["smoke"]), list(SEEDS), [], BUDGET)
    lines, reports = [], []
    sweep = threading.Thread(target=lambda: reports.extend(
        run_sweep_ray(jobs, RayOptions(retries=2), resume_supported=True, report=lines.append)))
    sweep.start()
    killed = {}
    deadline = time.monotonic() + 240
    while len(killed) < len(jobs):
        assert sweep.is_alive() and time.monotonic() < deadline, lines
        for job in jobs:
            if job.seed in killed or not (job.path / "checkpoints" / "episode_00000001.pt").exists():
                continue
            trainer = int((job.path / LOCK_FILE).read_text())
            with open(f"/proc/{trainer}/stat") as stat:
                worker = int(stat.read().rpartition(")")[2].split()[1])
            assert worker not in (1, os.getpid())
            os.kill(worker if job.seed == 0 else trainer, signal.SIGKILL)
            stat = Path(f"/proc/{trainer}/stat")
            while stat.exists() and "Z" not in stat.read_text().split()[2]:
                time.sleep(0.01)
            killed[job.seed] = len(rows(job.path))
        time.sleep(0.02)
    sweep.join(timeout=300)
    assert not sweep.is_alive()
    assert all(killed[seed] < len(reference[seed]) for seed in SEEDS), (killed, lines)
    assert [(r.outcome, r.attempts) for r in reports] == [("ran", 2), ("ran", 2)], lines
    retries = [line for line in lines if line.startswith("retry")]
    assert len(retries) == 2 and all("from episode_" in line for line in retries), lines
    assert any("smoke seed 0 (WorkerCrashedError" in line for line in retries), lines
    assert any("smoke seed 1 (killed by SIGKILL)" in line for line in retries), lines
    for job in jobs:
        assert rows(job.path) == reference[job.seed]
        assert run_state(job) == "finished"
        # The killed trainers' semaphores are removed by multiprocessing's tracker, silently.
        assert "leaked semaphore" not in job.log.read_text()


def test_a_run_that_always_fails_is_reported_and_the_other_one_finishes(tmp_path):
    out = tmp_path / "failing"
    good = plan(out, preset_conditions(["smoke"]), [0], [], 100)[0]
    bad = plan(out, preset_conditions(["smoke"]), [1], ["td3.buffer_size=1000000000000"], 100)[0]
    lines = []
    reports = run_sweep_ray([good, bad], RayOptions(retries=1), resume_supported=True, report=lines.append)
    assert [(r.outcome, r.attempts) for r in reports] == [("ran", 1), ("FAILED", 2)], lines
    assert "td3.buffer_size" in reports[1].error and reports[1].error.startswith("exit 2: error:")
    assert sum(line.startswith("retry   smoke seed 1") for line in lines) == 1
    assert any(line.startswith("FAILED  smoke seed 1 after 2 attempts") for line in lines)
    assert run_state(good) == "finished" and not bad.path.exists()


def test_sigterm_stops_a_sweep_on_its_own_ray_instance_with_a_checkpoint_per_run(tmp_path):
    """The command line without --address starts (and stops) its own local Ray instance. Started
    from a background shell, it ignores SIGINT, as does what it starts; SIGTERM still cancels its
    tasks, and each trainer saves a checkpoint and stops (exit 130), ready to resume."""
    out = tmp_path / "stopped"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.study.sweep", "--out", str(out), "--presets", "smoke", "--seeds", "0",
         "--env-steps", str(BUDGET), "--backend", "ray"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    run = out / "smoke" / "seed0"
    deadline = time.monotonic() + 240
    while not (run / "checkpoints" / "episode_00000001.pt").exists():
        assert sweep.poll() is None and time.monotonic() < deadline, sweep.stdout.read()
        time.sleep(0.02)
    sweep.send_signal(signal.SIGTERM)
    output, _ = sweep.communicate(timeout=120)
    assert sweep.returncode == 130, output
    log = (out / "smoke" / "seed0.log").read_text()
    assert "interrupt received" in log and f"continue with: python -m amtc.train --resume {run}" in log
    assert run_state(plan(out, preset_conditions(["smoke"]), [0], [], BUDGET)[0]) == "unfinished"


def test_runs_no_node_can_hold_are_named_rather_than_left_waiting_silently():
    """Ray keeps a task no node can hold waiting for one to join; the sweep says so at the start."""
    assert placement_warnings(2, 0) == []
    warning, = placement_warnings(4, 0)
    assert "no node has the 4 CPUs and 0 GPUs" in warning and "the largest has 2 CPUs, 0 GPUs" in warning
    assert placement_warnings(1, 0.5)
