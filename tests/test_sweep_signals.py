"""The local sweep driver and its trainers under signals, with real smoke runs in subprocesses:
a second driver on the same folder, a trainer hung up, the driver stopped by SIGHUP and killed by
SIGKILL. Every wait is bounded."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from amtc.runs.run_dir import LOCK_FILE, RunLock

REPO = Path(__file__).resolve().parent.parent
SWEEP = ["--presets", "smoke", "--seeds", "0", "--env-steps", "5000", "--jobs", "1"]
"""One smoke run, with a budget it never reaches here: a checkpoint after every episode."""

pytestmark = [pytest.mark.slow,  # subprocesses and whole runs: not in the quick lane (-m "not slow")
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")]


def default_hangup() -> None:
    """SIGHUP back to its default in the driver (and so its trainers): a suite run under ``nohup``
    hands its children an ignored SIGHUP, which the trainer rightly leaves ignored."""
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def start_driver(out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "benchmarks.study.sweep", "--out", str(out), *SWEEP], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            preexec_fn=default_hangup)


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, which nothing may reap here, does not)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rpartition(")")[2].split()[0] != "Z"
    except FileNotFoundError:
        return False


def wait_until(condition, what: str, driver: subprocess.Popen | None = None, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert driver is None or driver.poll() is None, f"the driver ended before {what}: {driver.stdout.read()}"
        assert time.monotonic() < deadline, f"no {what} in {timeout} s"
        time.sleep(0.05)


def checkpoints(run: Path) -> list[int]:
    return sorted(int(p.stem.split("_")[1]) for p in (run / "checkpoints").glob("episode_*.pt"))


def handles_stop_signals(pid: int) -> bool:
    """Whether the process catches SIGTERM and SIGHUP: a trainer does from its first batch on."""
    try:
        with open(f"/proc/{pid}/status") as status:
            caught = int(next(line for line in status if line.startswith("SigCgt:")).split()[1], 16)
    except (FileNotFoundError, StopIteration):
        return False
    return all(caught >> (number - 1) & 1 for number in (signal.SIGTERM, signal.SIGHUP))


def trainer_in_loop(run: Path, driver: subprocess.Popen, old_pid: int | None) -> int:
    """Wait for the driver's trainer (a new one) to train; returns its pid."""
    def training() -> bool:
        try:
            pid = int((run / LOCK_FILE).read_text())
        except (FileNotFoundError, ValueError):
            return False
        return pid not in (old_pid, driver.pid) and alive(pid) and handles_stop_signals(pid)

    wait_until(training, "trainer in its training loop", driver)
    return int((run / LOCK_FILE).read_text())


def test_one_driver_per_sweep_folder_and_no_trainer_outlives_its_driver(tmp_path):
    out = tmp_path / "sweep"
    run, log = out / "smoke" / "seed0", out / "smoke" / "seed0.log"
    started: list[subprocess.Popen] = []
    trainers: list[int] = []
    try:
        # A second driver, while the first one's trainer writes the run, exits 2 naming it.
        first = start_driver(out)
        started.append(first)
        trainers.append(trainer_in_loop(run, first, None))
        second = subprocess.run([sys.executable, "-m", "benchmarks.study.sweep", "--out", str(out), *SWEEP], cwd=REPO,
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2, second.stdout + second.stderr
        assert second.stderr.startswith(f"error: {out} is in use by another sweep driver (pid {first.pid})")
        assert second.stdout == "" and alive(trainers[0]) and (run / "metrics.csv").is_file()

        # A trainer's SIGHUP (its terminal closed) stops it as SIGINT does, with a checkpoint;
        # the driver reports the run failed with the trainer's last line.
        os.kill(trainers[0], signal.SIGHUP)
        output, _ = first.communicate(timeout=120)
        assert first.returncode == 1, output
        assert f"FAILED  smoke seed 0: exit 130: INFO amtc: stopped; continue with: python -m amtc.train " \
               f"--resume {run}" in output
        assert "interrupt received (SIGHUP)" in log.read_text() and checkpoints(run)

        # SIGHUP (a closed terminal) stops the driver as Ctrl-C does: its trainer saves a
        # checkpoint and stops, the driver exits 130.
        hung_up = start_driver(out)
        started.append(hung_up)
        trainers.append(trainer_in_loop(run, hung_up, trainers[-1]))
        hung_up.send_signal(signal.SIGHUP)
        output, _ = hung_up.communicate(timeout=120)
        assert hung_up.returncode == 130, output
        assert not alive(trainers[-1])
        assert "interrupt received (SIGINT)" in log.read_text()

        # A driver killed with SIGKILL takes its trainer with it: the trainer gets SIGTERM,
        # saves a checkpoint and stops, rather than run on with the folder locked.
        killed = start_driver(out)
        started.append(killed)
        trainers.append(trainer_in_loop(run, killed, trainers[-1]))
        at = checkpoints(run)[-1]
        os.kill(killed.pid, signal.SIGKILL)
        killed.wait(timeout=10)
        wait_until(lambda: not alive(trainers[-1]), "end of the orphaned trainer", timeout=60)
        text = log.read_text()
        assert "interrupt received (SIGTERM)" in text and text.rstrip().endswith(f"--resume {run}"), text[-2000:]
        assert checkpoints(run)[-1] >= at
        RunLock(run).release()
        assert "Traceback" not in text
    finally:
        for process in started:
            if process.poll() is None:
                process.kill()
                process.wait()
        for pid in trainers:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
