"""Run presets x seeds at one env-step budget, several runs at a time, resuming a stopped sweep.

    python -m benchmarks.sweep --out runs/sweep                       # 7 conditions x seeds 0-4, CPU scale
    python -m benchmarks.sweep --out runs/sweep --presets 1-teacher no-curriculum --seeds 0-6 \\
        --env-steps 200000 --jobs 2
    python -m benchmarks.sweep --out runs/sweep --scale paper --env-steps 25000000   # on a GPU box

Every run is ``python -m amtc.train --config PRESET --out OUT/PRESET/seedK`` with the same
overrides for every condition: the scale's (``--scale cpu`` makes the paper presets affordable
on a CPU: the light network, batch 128, 60/90-step trials; ``--scale paper`` changes nothing),
then ``--override`` ones, then the sweep's own: ``seed=K``, ``env_steps=BUDGET``,
``episodes=BUDGET`` (an episode takes at least one env step, so the env-step budget is always
the one that stops the run, and every condition gets the same steps, teachers' included),
``threads=1`` and ``log.progress_bar=false``. Each run's output goes to ``OUT/PRESET/seedK.log``.

A run folder is finished when its ``metrics.csv`` ends at or past the budget and reaches its
newest checkpoint; finished runs are skipped, so re-running the same command resumes a stopped
sweep. An unfinished run is resumed with ``python -m amtc.train --resume DIR`` when the trainer
has that option and the run has a checkpoint, else its files are deleted (under its
``run.lock``) and it starts again. A run whose trainer exits 0 short of the budget is a failure.
A folder whose saved config differs from the one the sweep would run is an error, never
overwritten. ``OUT/sweep.json`` records the commands, the overrides and the budget, for the
plots' summary (``python -m benchmarks.plot OUT``). One driver at a time runs a sweep folder: it
holds ``OUT/sweep.lock``, and a second one exits 2 naming the first one's pid.

Ctrl-C, SIGTERM and SIGHUP (unless ``nohup`` ignores it) stop the sweep: each running trainer
gets SIGINT, saves a checkpoint and exits, then the driver exits 130. A driver that dies without
stopping them (SIGKILL) takes them with it: on Linux each trainer gets SIGTERM when its driver
dies, and stops the same way.

``--backend ray`` runs each run as a Ray task instead (``benchmarks/ray_backend.py``): on a local
Ray instance sized to this machine, or with ``--address`` on a cluster whose nodes share OUT.
Each task asks for ``--cpus-per-run`` CPUs (default: the run's ``collector.processes``) and
``--gpus-per-run`` GPUs; Ray decides how many run at once. A run that fails (its process or
node dies, the trainer exits non-zero) is tried again ``--retries`` times, resuming from its
newest checkpoint. docs/cluster.md says how to run a sweep on a cluster.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import shlex
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import torch

from amtc.experiment.config import config_to_dict, load_config, read_config
from amtc.experiment.files import UserError, atomic_write_bytes, write_error
from amtc.experiment.run_dir import CHECKPOINT_DIR, CONFIG_FILE, LOCK_FILE, METRICS_FILE, RunLock, RunLockedError
from benchmarks.stats import read_metrics
from benchmarks.sweep_errors import SweepError, parent_death_signal, trainer_environment, trainer_failure

REPO = Path(__file__).resolve().parent.parent

DEFAULT_PRESETS = ("1-teacher", "2-teacher", "4-teacher", "no-curriculum", "no-bc",
                   "random-teacher", "trace-bc")
DEFAULT_SEEDS = "0-4"
SWEEP_FILE = "sweep.json"
SWEEP_LOCK = "sweep.lock"
RESERVED_KEYS = ("seed", "env_steps", "episodes", "threads", "log.progress_bar")
"""Keys the sweep sets for every run itself; an ``--override`` of one is an error."""


@dataclass(frozen=True)
class Scale:
    """Overrides applied to every condition, and the default budget in env steps."""

    overrides: tuple[str, ...]
    env_steps: int
    about: str


SCALES = {
    "cpu": Scale(
        overrides=(
            "network.preset=light", "network.car_frame=true", "td3.batch_size=128",
            "td3.buffer_size=20000", "td3.gradient_steps=2", "td3.exploration_sigma=0.5",
            "td3.exploration_correlation=0.9", "game.teacher_steps=60", "game.student_steps=90",
            "eval.max_steps=90", "eval.max_goal_distance=5", "eval.every_episodes=40",
            "eval.train_goals=50", "eval.racetrack_goals=20",
        ),
        env_steps=100_000,
        about="the paper presets made affordable on a CPU with the default preset's settings: light "
              "network with car-frame features, batch 128, 2 gradient steps an update, correlated "
              "exploration, 60/90-step trials, 50 + 20 held-out goals within 5 m",
    ),
    "paper": Scale(overrides=(), env_steps=25_000_000,
                   about="the presets unchanged (paper network and trials; for a GPU); 25M env "
                         "steps is the most the paper's 10k episodes can take"),
}


@dataclass(frozen=True)
class Job:
    """One run of the sweep."""

    preset: str
    seed: int
    path: Path
    overrides: tuple[str, ...]
    env_steps: int

    @property
    def log(self) -> Path:
        return self.path.parent / f"{self.path.name}.log"

    def command(self, resume: bool = False) -> list[str]:
        if resume:
            return [sys.executable, "-m", "amtc.train", "--resume", str(self.path)]
        return [sys.executable, "-m", "amtc.train", "--config", self.preset, "--out", str(self.path),
                *self.overrides]


def parse_seeds(text: str) -> list[int]:
    """``0-4`` -> 0..4, ``0,2,7`` -> those, ``3`` -> [3]; ranges and lists can be mixed."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        low, dash, high = part.partition("-")
        try:
            values = range(int(low), int(high) + 1) if dash else [int(low)]
        except ValueError:
            raise SweepError(f"--seeds must look like 0-4 or 0,2,7, got {text!r}") from None
        if not values or min(values) < 0:
            raise SweepError(f"--seeds must name seeds >= 0 in increasing ranges, got {text!r}")
        seeds.extend(v for v in values if v not in seeds)
    return seeds


def run_overrides(common: Sequence[str], seed: int, env_steps: int) -> tuple[str, ...]:
    """The overrides of one run: the common ones, then the sweep's own (which win)."""
    for override in common:
        key = override.partition("=")[0].strip()
        if key in RESERVED_KEYS:
            raise SweepError(f"--override {override!r}: the sweep sets {key} itself "
                             f"(use --seeds / --env-steps)")
    return (*common, f"seed={seed}", f"env_steps={env_steps}", f"episodes={env_steps}",
            "threads=1", "log.progress_bar=false")


def plan(out: str | Path, presets: Sequence[str], seeds: Sequence[int], common: Sequence[str],
         env_steps: int) -> list[Job]:
    """The sweep's runs, seed by seed (every condition's first seeds run first, so a sweep cut
    short still compares all conditions). Each config is built once here, so a bad preset or
    override fails before anything runs."""
    if env_steps < 1:
        raise SweepError(f"--env-steps must be positive, got {env_steps}")
    jobs = []
    for seed in seeds:
        for preset in presets:
            overrides = run_overrides(common, seed, env_steps)
            load_config(preset, overrides)
            jobs.append(Job(preset, seed, Path(out) / preset / f"seed{seed}", overrides, env_steps))
    return jobs


def run_state(job: Job) -> str:
    """``new`` (no run yet), ``finished`` (its metrics reach the budget and its newest
    checkpoint) or ``unfinished``.

    Raises ``SweepError`` when the folder holds something else than this job's run, or a
    ``metrics.csv`` that cannot be read."""
    path = job.path
    if not path.exists() or (path.is_dir() and all(p.name == LOCK_FILE for p in path.iterdir())):
        return "new"
    if not (path / CONFIG_FILE).is_file():
        raise SweepError(f"{path} is not empty and holds no {CONFIG_FILE}: not a run of this "
                         f"sweep; move it away")
    expected = config_to_dict(load_config(job.preset, job.overrides))
    if config_to_dict(read_config(path / CONFIG_FILE)) != expected:
        raise SweepError(f"{path} holds a run with another config than this sweep's (other "
                         f"overrides or budget?); use another --out or move it away")
    last = last_row(job)
    if last is None:
        return "unfinished"
    episode, steps = last
    if (steps >= job.env_steps or episode >= expected["episodes"]) and episode >= newest_checkpoint(job):
        return "finished"
    return "unfinished"


def last_row(job: Job) -> tuple[float, float] | None:
    """The episode and env steps of the last row of the run's ``metrics.csv``, None when it has
    none; a file that cannot be read is a ``SweepError`` naming it."""
    metrics = job.path / METRICS_FILE
    if not metrics.is_file():
        return None
    try:
        columns = read_metrics(metrics)
    except ValueError as error:
        raise SweepError(f"{error}; move it away (a resumed run writes back the rows its "
                         f"checkpoint holds)") from None
    steps, episodes = columns.get("env_steps"), columns.get("episode")
    if steps is None or episodes is None or steps.size == 0:
        return None
    return float(episodes[-1]), float(steps[-1])


def newest_checkpoint(job: Job) -> int:
    """The episode of the run's newest checkpoint (by its file name), 0 when it has none."""
    episodes = [int(match.group(1)) for file in (job.path / CHECKPOINT_DIR).glob("episode_*.pt")
                if (match := re.fullmatch(r"episode_(\d+)\.pt", file.name))]
    return max(episodes, default=0)


def short_of_budget(job: Job) -> str:
    """Why a run whose trainer exited 0 is not finished, or "" when it is: a run below its
    budget is never done."""
    try:
        if run_state(job) == "finished":
            return ""
        last = last_row(job)
    except SweepError as error:
        return f"exit 0, but {error}"
    where = "no rows" if last is None else f"ends at episode {last[0]:.0f}, {last[1]:,.0f} env steps"
    return (f"exit 0 short of the budget: {METRICS_FILE} {where} (budget {job.env_steps:,} env steps, "
            f"newest checkpoint after episode {newest_checkpoint(job)})")


def can_resume(job: Job, resume_supported: bool) -> bool:
    return resume_supported and any((job.path / CHECKPOINT_DIR).glob("episode_*.pt"))


def train_supports_resume() -> bool:
    """Whether ``python -m amtc.train`` has a ``--resume`` option (read from its --help)."""
    result = subprocess.run([sys.executable, "-m", "amtc.train", "--help"], cwd=REPO, env=_child_env(),
                            capture_output=True, text=True, timeout=120)
    return result.returncode == 0 and "--resume" in result.stdout


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    return env


def in_use(path: Path) -> str | None:
    """The pid of the process that holds a run folder's ``run.lock``, None when none does."""
    if not path.is_dir():
        return None
    try:
        RunLock(path).release()
    except RunLockedError as error:
        return error.pid
    return None


def check_not_in_use(jobs: Sequence[Job], states: dict[Job, str]) -> None:
    """Refuse to run while a process the sweep did not start (a trainer started by hand, one
    that outlived an earlier driver) holds an unfinished run's folder: the sweep would report
    it failed and start the next run beside it."""
    for job in jobs:
        if states[job] == "finished":
            continue
        holder = in_use(job.path)
        if holder is not None:
            raise SweepError(f"{job.path} is in use by another training process (pid {holder}); "
                             f"wait for it to end, or stop it (kill {holder}: it saves a checkpoint), "
                             f"then run the sweep again")


def remove_run(path: Path) -> None:
    """Delete an unfinished run's files to start it again, holding its ``run.lock`` throughout,
    so that a trainer still writing the folder never has it pulled from under it. The lock file
    stays: a trainer that waits for the lock waits on this file, not on a new one."""
    try:
        lock = RunLock(path)
    except RunLockedError as error:
        raise SweepError(f"{path} is in use by another training process (pid {error.pid}); it is "
                         f"not removed: wait for that process to end, or stop it") from None
    try:
        for child in path.iterdir():
            if child.name == LOCK_FILE:
                continue
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
    finally:
        lock.release()


def pending_runs(jobs: Sequence[Job], resume_supported: bool) -> tuple[list[Job], list[tuple[Job, list[str], str]]]:
    """The finished jobs, and every other one with the command that runs it and how (``new``,
    ``resume``, or ``unfinished``: a run without a checkpoint, deleted here to start over)."""
    states = {job: run_state(job) for job in jobs}
    todo = []
    for job in jobs:
        if states[job] == "finished":
            continue
        resume = states[job] == "unfinished" and can_resume(job, resume_supported)
        if states[job] == "unfinished" and not resume:
            remove_run(job.path)
        todo.append((job, job.command(resume), "resume" if resume else states[job]))
    return [job for job in jobs if states[job] == "finished"], todo


Runner = Callable[[Job, list[str]], int]
"""Runs one job's command to its end; returns its exit status."""


class SubprocessRunner:
    """Runs each command as a child process, its output appended to the job's log.

    Children get their own session, so a Ctrl-C reaches only the sweep, which then ``stop``s
    them: one SIGINT each (a trainer may checkpoint on it), then a kill after ``grace`` seconds.
    A child gets SIGTERM when the thread that started it ends (Linux): if this process is
    killed without stopping them, its trainers checkpoint and stop rather than run on, orphaned
    (``parent_death_signal``; the thread lives while it waits for its child)."""

    def __init__(self, grace: float = 60.0):
        self.grace = grace
        self._live: set[subprocess.Popen] = set()
        self._lock = threading.Lock()
        self._stopping = False

    def __call__(self, job: Job, command: list[str]) -> int:
        job.log.parent.mkdir(parents=True, exist_ok=True)
        with open(job.log, "ab") as log:
            stamp = datetime.datetime.now().isoformat(timespec="seconds")
            log.write(f"# {stamp} {shlex.join(command)}\n".encode())
            log.flush()
            with self._lock:
                if self._stopping:
                    return -signal.SIGINT
                process = subprocess.Popen(command, cwd=REPO, env=trainer_environment(_child_env()),
                                           stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                           preexec_fn=parent_death_signal(signal.SIGTERM))
                self._live.add(process)
            try:
                return process.wait()
            finally:
                with self._lock:
                    self._live.discard(process)

    def stop(self) -> None:
        with self._lock:
            self._stopping = True
            processes = list(self._live)
        for process in processes:
            process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(timeout=self.grace)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@dataclass(frozen=True)
class RunReport:
    """One run's line in the sweep's final table."""

    job: Job
    outcome: str
    attempts: int
    seconds: float | None
    where: str
    error: str


def final_table(reports: Sequence[RunReport]) -> str:
    """One line per run: what became of it, its attempts and time, where it ran, how far it got
    (its last metrics row) and, for a failed run, its error."""
    header = ("run", "outcome", "attempts", "time", "where", "env steps", "success", "error")
    rows = [header]
    for report in reports:
        steps = success = "-"
        metrics = report.job.path / METRICS_FILE
        try:
            columns = read_metrics(metrics) if metrics.is_file() else {}
        except ValueError:
            columns = {}
        if columns.get("env_steps") is not None and columns["env_steps"].size:
            steps = f"{columns['env_steps'][-1]:,.0f}"
            success = f"{columns['success_rate'][-1]:.2f}"
        rows.append((f"{report.job.preset} seed {report.job.seed}", report.outcome, str(report.attempts),
                     "-" if report.seconds is None else f"{report.seconds:.0f} s", report.where or "-",
                     steps, success, report.error))
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    return "\n".join("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in rows)


@dataclass
class SweepResult:
    """What became of the jobs; ``errors`` says why each failed one did (its exit status, a
    signal, its log's error line, or a run short of its budget)."""

    skipped: list[Job]
    succeeded: list[Job]
    failed: list[tuple[Job, int]]
    errors: dict[Job, str]


def check_jobs(workers: int) -> None:
    if workers < 1:
        raise SweepError(f"--jobs must be >= 1, got {workers}")


def run_sweep(jobs: Sequence[Job], runner: Runner, *, workers: int, resume_supported: bool = False,
              on_start: Callable[[Job, str], None] | None = None,
              on_done: Callable[[Job, int, str], None] | None = None) -> SweepResult:
    """Run the jobs not yet finished, ``workers`` at a time.

    Unfinished runs are resumed (see ``can_resume``) or deleted and started over. A job fails
    when its command exits non-zero, or exits 0 with its run short of the budget. ``on_done``
    gets the job, its exit status and its error ("" when it succeeded). On KeyboardInterrupt
    the runner's ``stop()`` (when it has one) ends the running jobs, queued ones are dropped,
    and the interrupt is raised again."""
    check_jobs(workers)
    finished, todo = pending_runs(jobs, resume_supported)
    result = SweepResult(skipped=finished, succeeded=[], failed=[], errors={})
    executor = ThreadPoolExecutor(max_workers=workers)
    try:
        futures = {}
        for job, command, how in todo:
            futures[executor.submit(runner, job, command)] = job
            if on_start is not None:
                on_start(job, how)
        for future in as_completed(futures):
            job = futures[future]
            code = future.result()
            error = trainer_failure(code, job.log) if code != 0 else short_of_budget(job)
            if error:
                result.failed.append((job, code))
                result.errors[job] = error
            else:
                result.succeeded.append(job)
            if on_done is not None:
                on_done(job, code, error)
    except KeyboardInterrupt:
        stop = getattr(runner, "stop", None)
        if stop is not None:
            stop()
        executor.shutdown(wait=True, cancel_futures=True)
        raise
    executor.shutdown(wait=True)
    return result


def read_record(out: str | Path) -> dict | None:
    """``OUT/sweep.json``, None when there is none; one that is not a sweep record (torn,
    not JSON, not text, another shape) is a ``SweepError`` naming it."""
    path = Path(out) / SWEEP_FILE
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise SweepError(f"{path} is not a readable sweep record ({error}); move it away or use "
                         f"another --out") from None
    lists = ("commands", "presets", "seeds", "overrides")
    if not isinstance(record, dict) or not all(isinstance(record.get(key, []), list) for key in lists):
        raise SweepError(f"{path} is not a sweep record (a JSON object with the lists {', '.join(lists)}); "
                         f"move it away or use another --out")
    return record


def check_invocation(out: str | Path, record: dict) -> dict | None:
    """The earlier invocations' record, after checking that it has this command's budget and
    overrides (``SweepError`` otherwise); reads only."""
    old = read_record(out)
    if old is None:
        return None
    for key in ("env_steps", "overrides"):
        if old.get(key) != record[key]:
            raise SweepError(f"{Path(out) / SWEEP_FILE} was run with {key}={old.get(key)!r}, this "
                             f"command has {record[key]!r}; use another --out")
    return old


def record_invocation(out: str | Path, record: dict) -> dict:
    """Write ``OUT/sweep.json``: the budget and overrides (which must match an earlier
    invocation's) and every command that ran the sweep, presets and seeds merged."""
    path = Path(out) / SWEEP_FILE
    old = check_invocation(out, record)
    if old is not None:
        record = {**record,
                  "commands": old.get("commands", []) + record["commands"],
                  "presets": list(dict.fromkeys(old.get("presets", []) + record["presets"])),
                  "seeds": sorted(set(old.get("seeds", [])) | set(record["seeds"]))}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise write_error(path.parent, error) from error
    atomic_write_bytes(path, (json.dumps(record, indent=2) + "\n").encode("utf-8"))
    return record


def lock_sweep(out: Path) -> RunLock:
    """Hold ``OUT/sweep.lock`` while this driver runs the sweep: a second driver would take the
    first one's running runs for unfinished ones and start them again."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise write_error(out, error) from error
    try:
        return RunLock(out, SWEEP_LOCK)
    except RunLockedError as error:
        raise SweepError(f"{out} is in use by another sweep driver (pid {error.pid}); wait for it "
                         f"to end, or stop it (kill {error.pid}: its runs save a checkpoint), "
                         f"then run this command again") from None


def machine() -> dict:
    return {"cores": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
            "torch": torch.__version__, "torch_threads_per_run": 1}


def _git_commit() -> str | None:
    try:
        result = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, timeout=10)
    except OSError:
        return None
    return result.stdout.strip() or None


def _interrupt(signum, frame):
    """SIGTERM and SIGHUP (unless ignored, as ``nohup`` does) stop the sweep as Ctrl-C does, so
    the runs (in their own sessions) are stopped with a checkpoint rather than orphaned."""
    raise KeyboardInterrupt


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="sweep folder (run folders go in OUT/PRESET/seedK)")
    parser.add_argument("--presets", nargs="+", default=list(DEFAULT_PRESETS), metavar="PRESET",
                        help=f"conditions (default: {' '.join(DEFAULT_PRESETS)})")
    parser.add_argument("--seeds", default=DEFAULT_SEEDS, help=f"seeds, e.g. 0-4 or 0,2,7 (default: {DEFAULT_SEEDS})")
    parser.add_argument("--scale", choices=sorted(SCALES), default="cpu",
                        help="; ".join(f"{name}: {s.about}" for name, s in SCALES.items()))
    parser.add_argument("--env-steps", type=int, default=None,
                        help="budget per run in env steps, teachers' and student's together "
                             f"(default: the scale's, {', '.join(f'{n} {s.env_steps:,}' for n, s in SCALES.items())})")
    parser.add_argument("--override", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help="more overrides for every condition, after the scale's (one or more, "
                             "repeatable: --override a=1 b=2 --jobs 1 --override c=3)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="runs at a time, local backend (default: cores)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local: child processes on this machine, --jobs at a time; ray: one Ray "
                             "task per run, as many at once as the cluster's resources allow")
    ray_options = parser.add_argument_group("ray backend")
    ray_options.add_argument("--address", default=None,
                             help="Ray cluster to join (e.g. auto, or HEAD:6379); default: RAY_ADDRESS if "
                                  "set, else a new local Ray instance sized to this machine")
    ray_options.add_argument("--cpus-per-run", type=float, default=None,
                             help="CPUs each run asks for (default: its collector.processes)")
    ray_options.add_argument("--gpus-per-run", type=float, default=0.0,
                             help="GPUs each run asks for, may be a fraction (default: 0; with a GPU, "
                                  "device=auto trains on it)")
    ray_options.add_argument("--retries", type=int, default=2,
                             help="times a failed run is tried again, from its newest checkpoint (default: 2)")
    parser.add_argument("--dry-run", action="store_true", help="list the runs and their state, run nothing")
    return parser.parse_args(argv)


def _ray_options(args: argparse.Namespace):
    """The Ray backend's options; its module is imported only here, so the core install (without
    Ray) runs the local backend."""
    try:
        from benchmarks.ray_backend import RayOptions
    except ImportError as error:
        raise SweepError(f"--backend ray needs Ray ({error}); install it with pip install -e \".[ray]\"") from None
    options = RayOptions(address=args.address, cpus_per_run=args.cpus_per_run,
                         gpus_per_run=args.gpus_per_run, retries=args.retries)
    options.validate()
    return options


def _run_locally(jobs: Sequence[Job], workers: int, resume_supported: bool,
                 runner: Runner | None = None) -> list[RunReport]:
    def done(job: Job, code: int, error: str) -> None:
        print(f"FAILED  {job.preset} seed {job.seed}: {error}" if error else f"done  {job.preset} seed {job.seed}")

    result = run_sweep(
        jobs, runner or SubprocessRunner(), workers=workers, resume_supported=resume_supported,
        on_start=lambda job, how: print(f"queued  {job.preset} seed {job.seed} ({how}), log {job.log}"),
        on_done=done,
    )
    outcomes = {job: RunReport(job, "finished before", 0, None, "", "") for job in result.skipped}
    outcomes.update((job, RunReport(job, "ran", 1, None, platform.node(), "")) for job in result.succeeded)
    outcomes.update((job, RunReport(job, "FAILED", 1, None, platform.node(), result.errors[job]))
                    for job, _ in result.failed)
    return [outcomes[job] for job in jobs]


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} is a file, not a folder; pick another --out")


def main(argv: list[str] | None = None) -> int:
    """Exit 0 when every run finished, 1 when one failed, 130 when stopped, 2 on a bad option or
    folder (one ``error:`` line, and nothing written before the check)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    scale = SCALES[args.scale]
    env_steps = args.env_steps if args.env_steps is not None else scale.env_steps
    common = [*scale.overrides, *args.override]
    on_ray = args.backend == "ray"
    try:
        if not on_ray and args.address is not None:
            raise SweepError("--address is for --backend ray")
        check_jobs(args.jobs)
        ray_options = _ray_options(args) if on_ray else None
        # Ray workers on other nodes read the run folders by path: never relative to this shell.
        out = Path(args.out).resolve() if on_ray else Path(args.out)
        _check_out(out)
        jobs = plan(out, args.presets, parse_seeds(args.seeds), common, env_steps)
        record = {
            "commands": [shlex.join(["python", "-m", "benchmarks.sweep", *argv])],
            "scale": args.scale, "scale_overrides": list(scale.overrides), "extra_overrides": list(args.override),
            "overrides": common, "env_steps": env_steps, "presets": list(args.presets),
            "seeds": sorted({job.seed for job in jobs}), "jobs": args.jobs, "backend": args.backend,
        }
        check_invocation(out, record)
        states = {job: run_state(job) for job in jobs}
    except (SweepError, UserError, ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.dry_run:
        for job in jobs:
            print(f"{states[job]:>10}  {shlex.join(job.command())}")
        return 0
    record.update(started=datetime.datetime.now().isoformat(timespec="seconds"),
                  git_commit=_git_commit(), machine=machine())
    if on_ray:
        record["ray"] = {"address": args.address or os.environ.get("RAY_ADDRESS") or "local",
                         "cpus_per_run": args.cpus_per_run, "gpus_per_run": args.gpus_per_run,
                         "retries": args.retries}
    try:
        lock = lock_sweep(out)
    except (SweepError, UserError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        return _run(jobs, args, out, record, ray_options)
    finally:
        lock.release()


def _run(jobs: Sequence[Job], args: argparse.Namespace, out: Path, record: dict, ray_options) -> int:
    """The sweep, under its lock: the run folders are read again (another driver may have just
    ended), the invocation recorded, the runs run."""
    on_ray = args.backend == "ray"
    try:
        states = {job: run_state(job) for job in jobs}
        check_not_in_use(jobs, states)
        record_invocation(out, record)
    except (SweepError, UserError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    # A Ray retry resumes, so the Ray backend always asks whether the trainer can.
    resume_supported = (on_ray or "unfinished" in states.values()) and train_supports_resume()
    at_once = "as many at a time as Ray's resources allow" if on_ray else f"{args.jobs} at a time"
    print(f"sweep: {len(jobs)} runs ({sum(s == 'finished' for s in states.values())} finished), "
          f"budget {record['env_steps']:,} env steps, {at_once}, overrides: {' '.join(record['overrides']) or 'none'}")
    signal.signal(signal.SIGTERM, _interrupt)
    if signal.getsignal(signal.SIGHUP) != signal.SIG_IGN:  # under nohup, a closed terminal stops nothing
        signal.signal(signal.SIGHUP, _interrupt)
    try:
        if on_ray:
            from benchmarks.ray_backend import run_sweep_ray

            reports = run_sweep_ray(jobs, ray_options, resume_supported=resume_supported)
        else:
            reports = _run_locally(jobs, args.jobs, resume_supported)
    except KeyboardInterrupt:
        print("interrupted: running jobs stopped; run the same command again to resume", file=sys.stderr)
        return 130
    except SweepError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    failed = [report for report in reports if report.outcome == "FAILED"]
    print(f"sweep: {sum(r.outcome == 'ran' for r in reports)} ran, "
          f"{sum(r.outcome == 'finished before' for r in reports)} already finished, {len(failed)} failed")
    print(final_table(reports))
    for report in failed:
        print(f"  failed: {report.job.preset} seed {report.job.seed} ({report.error}), see {report.job.log}",
              file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
