"""Run conditions x seeds, several runs at a time, resuming a stopped sweep and committing its results.

    python -m benchmarks.study.sweep --out runs/study/arena --jobs 2    # the study: 9 conditions x seeds 0-4
    python -m benchmarks.study.sweep --list-conditions                 # each condition and its overrides
    python -m benchmarks.study.sweep --out runs/x --conditions 1x4 no-bc --seeds 0-1 --results none
    python -m benchmarks.study.sweep --out runs/paper --presets 1-teacher no-curriculum   # paper presets, on a GPU
    python -m benchmarks.study.sweep --out runs/noise --conditions 1x4 --vary game.start_noise=0.1,0.5 --results none

A condition is a set of overrides of one base preset (``--base``, default ``default``), defined
once in ``benchmarks/study/conditions.py``; ``--presets`` runs whole presets instead, each as it
is; ``--vary KEY=V1,V2,...`` runs each condition once per value, a condition of its own
(``1x4+start_noise=0.1``). Every run is ``python -m amtc.train --config BASE --out
OUT/CONDITION/seedK`` with the condition's overrides, then the ``--override`` ones (the same for
every condition), then the sweep's own: ``seed=K``, ``threads=1``, ``log.progress_bar=false``
and, with ``--env-steps``,
``env_steps=BUDGET episodes=BUDGET`` (an episode takes at least one env step, so the budget is
then what stops every run: the same steps for every condition, teachers' included). Without
``--env-steps`` every run runs its config's episodes. Each run's output goes to
``OUT/CONDITION/seedK.log``.

A run folder is finished when its ``metrics.csv`` reaches its episodes (or budget) and its newest
checkpoint; finished runs are skipped, so re-running the same command resumes a stopped sweep.
An unfinished run is resumed with ``python -m amtc.train --resume DIR`` when the trainer has that
option and the run has a checkpoint, else its files are deleted (under its ``run.lock``) and it
starts again. A run whose trainer exits 0 short of its end is a failure. After a run fails for a
full disk, the queued ones are not started (reported ``not started``). Once a finished run is
committed, its checkpoints but the newest are deleted (a ``cpu-random`` checkpoint is 1.9-3.6
GB). A folder whose saved config differs from the one the sweep would run is an error, never
overwritten.

With ``--results DIR`` (the study's default: ``benchmarks/results/study/arena`` for the default
base, when no ``--override``, ``--vary`` or ``--env-steps`` changes its runs; ``none`` for no
results) each finished run's ``metrics.csv``, ``config.yaml`` and ``trials.csv`` are copied to
``DIR/CONDITION/seedK/`` as it finishes, with a ``command.txt`` naming the commit and the command
that reproduces it (``benchmarks/study/committed.py``); a run whose copy there is finished counts
as done, so on a fresh machine, where OUT is gone, the sweep runs only the missing ones.

``OUT/sweep.json`` records the commands, the conditions, the overrides, the budget and the commit
(``git_commit``, ``git_dirty``). One driver at a time runs a sweep folder: it holds
``OUT/sweep.lock``, and a second one exits 2 naming the first one's pid.

Ctrl-C, SIGTERM and SIGHUP (unless ``nohup`` ignores it) stop the sweep: each running trainer
gets SIGINT, saves a checkpoint and exits, then the driver exits 130. A driver that dies without
stopping them (SIGKILL) takes them with it: on Linux each trainer gets SIGTERM when its driver
dies, and stops the same way.

``--backend ray`` runs each run as a Ray task instead (``benchmarks/study/ray_backend.py``): on a
local Ray instance sized to this machine, or with ``--address`` on a cluster whose nodes share OUT.
Each task asks for ``--cpus-per-run`` CPUs (default: the run's ``collector.processes``) and
``--gpus-per-run`` GPUs; Ray decides how many run at once. A run that fails (its process or
node dies, the trainer exits non-zero) is tried again ``--retries`` times, resuming from its
newest checkpoint. docs/cluster.md says how to run a sweep on a cluster; docs/study.md how to
run, resume and summarise the study.
"""

from __future__ import annotations

import argparse
import datetime
import errno
import json
import os
import platform
import shlex
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import torch

from amtc.runs.files import UserError, atomic_write_bytes, write_error
from amtc.runs.run_dir import METRICS_FILE, RunLock, RunLockedError
from benchmarks.study.committed import Source, git_source, publish
from benchmarks.study.conditions import (
    DEFAULT_BASE,
    STUDY_CONDITIONS,
    STUDY_RESULTS,
    Condition,
    base_conditions,
    listing,
    preset_conditions,
    study_condition,
    varied,
)
from benchmarks.study.runs import (
    COMMITTED,
    REPO,
    Job,
    RunReport,
    drop_older_checkpoints,
    job_state,
    pending_runs,
    short_of_budget,
)
from benchmarks.study.stats import read_metrics
from benchmarks.study.sweep_errors import SweepError, parent_death_signal, trainer_environment, trainer_failure

DEFAULT_SEEDS = "0-4"
SWEEP_FILE = "sweep.json"
SWEEP_LOCK = "sweep.lock"
DISK_FULL = os.strerror(errno.ENOSPC)
"""What a trainer's error line says when the disk is full (``No space left on device``)."""
DISK_FULL_SKIP = "not started: an earlier run found the disk full; free some space and run the same command again"
NO_RESULTS = "none"
"""``--results none``: commit nothing."""
RESERVED_KEYS = ("seed", "env_steps", "episodes", "threads", "log.progress_bar")
"""Keys the sweep sets for every run itself; an ``--override`` of one is an error."""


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


def run_overrides(condition: Condition, common: Sequence[str], seed: int, env_steps: int | None) -> tuple[str, ...]:
    """The overrides of one run: the condition's, the common ones, then the sweep's own (which win)."""
    for override in (*condition.overrides, *common):
        key = override.partition("=")[0].strip()
        if key in RESERVED_KEYS:
            raise SweepError(f"override {override!r}: the sweep sets {key} itself "
                             f"(use --seeds / --env-steps)")
    budget = () if env_steps is None else (f"env_steps={env_steps}", f"episodes={env_steps}")
    return (*condition.overrides, *common, f"seed={seed}", *budget, "threads=1", "log.progress_bar=false")


def plan(out: str | Path, conditions: Sequence[Condition], seeds: Sequence[int], common: Sequence[str],
         env_steps: int | None = None, *, base: str = DEFAULT_BASE, results: str | Path | None = None) -> list[Job]:
    """The sweep's runs, seed by seed (every condition's first seeds run first, so a sweep cut
    short still compares all conditions), each condition on its own preset or else ``base``.
    Each config is built once here, so a bad condition, preset or override fails before anything
    runs. With ``results``, each run's committed copy is ``results/CONDITION/seedK``."""
    if env_steps is not None and env_steps < 1:
        raise SweepError(f"--env-steps must be positive, got {env_steps}")
    names = [condition.name for condition in conditions]
    if len(set(names)) != len(names):
        raise SweepError(f"a condition is named twice: {' '.join(names)}")
    jobs = []
    for seed in seeds:
        for condition in conditions:
            overrides = run_overrides(condition, common, seed, env_steps)
            preset = condition.preset or base
            folder = f"{condition.name}/seed{seed}"
            job = Job(preset, seed, Path(out) / folder, overrides, env_steps, condition.name,
                      None if results is None else Path(results) / folder)
            job.config()
            jobs.append(job)
    return jobs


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
        if states[job] in ("finished", COMMITTED):
            continue
        holder = in_use(job.path)
        if holder is not None:
            raise SweepError(f"{job.path} is in use by another training process (pid {holder}); "
                             f"wait for it to end, or stop it (kill {holder}: it saves a checkpoint), "
                             f"then run the sweep again")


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


def final_table(reports: Sequence[RunReport]) -> str:
    """One line per run: what became of it, its attempts and time, where it ran, how far it got
    (its last metrics row) and, for a failed run, its error."""
    header = ("run", "outcome", "attempts", "time", "where", "env steps", "success", "error")
    rows = [header]
    for report in reports:
        steps = success = "-"
        metrics = report.job.path / METRICS_FILE
        if not metrics.is_file() and report.job.results is not None:
            metrics = report.job.results / METRICS_FILE
        try:
            columns = read_metrics(metrics) if metrics.is_file() else {}
        except ValueError:
            columns = {}
        if columns.get("env_steps") is not None and columns["env_steps"].size:
            steps = f"{columns['env_steps'][-1]:,.0f}"
            success = f"{columns['success_rate'][-1]:.2f}"
        rows.append((report.job.name, report.outcome, str(report.attempts),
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

    Unfinished runs are resumed (see ``runs.can_resume``) or deleted and started over. A job fails
    when its command exits non-zero, or exits 0 with its run short of the budget. Once a run fails
    for a full disk, the queued ones are not started (they would fail the same way): each fails
    with :data:`DISK_FULL_SKIP`, and the same command resumes them once there is room. ``on_done``
    gets the job, its exit status and its error ("" when it succeeded). On KeyboardInterrupt
    the runner's ``stop()`` (when it has one) ends the running jobs, queued ones are dropped,
    and the interrupt is raised again."""
    check_jobs(workers)
    finished, todo = pending_runs(jobs, resume_supported)
    result = SweepResult(skipped=finished, succeeded=[], failed=[], errors={})
    disk_full = threading.Event()

    def run_unless_disk_full(job: Job, command: list[str]) -> tuple[int, str]:
        """The job's exit status and error, judged in its worker thread, so that a full disk
        stops the next queued run from starting."""
        if disk_full.is_set():
            return 1, DISK_FULL_SKIP
        code = runner(job, command)
        error = trainer_failure(code, job.log) if code != 0 else short_of_budget(job)
        if code != 0 and DISK_FULL in error:
            disk_full.set()
        return code, error

    executor = ThreadPoolExecutor(max_workers=workers)
    try:
        futures = {}
        for job, command, how in todo:
            futures[executor.submit(run_unless_disk_full, job, command)] = job
            if on_start is not None:
                on_start(job, how)
        for future in as_completed(futures):
            job = futures[future]
            code, error = future.result()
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
    lists = ("commands", "conditions", "seeds", "overrides")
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
    invocation's) and every command that ran the sweep, conditions and seeds merged."""
    path = Path(out) / SWEEP_FILE
    old = check_invocation(out, record)
    if old is not None:
        record = {**record,
                  "commands": old.get("commands", []) + record["commands"],
                  "conditions": list(dict.fromkeys(old.get("conditions", []) + record["conditions"])),
                  "condition_overrides": {**old.get("condition_overrides", {}),
                                          **record.get("condition_overrides", {})},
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


def _interrupt(signum, frame):
    """SIGTERM and SIGHUP (unless ignored, as ``nohup`` does) stop the sweep as Ctrl-C does, so
    the runs (in their own sessions) are stopped with a checkpoint rather than orphaned."""
    raise KeyboardInterrupt


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.study.sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=None, help="sweep folder (run folders go in OUT/CONDITION/seedK)")
    parser.add_argument("--base", default=None,
                        help=f"the preset the conditions change (default: {DEFAULT_BASE})")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--conditions", nargs="+", default=None, metavar="NAME",
                       help="conditions of the study to run (default: the base's; all for default, "
                            f"{' '.join(c.name for c in STUDY_CONDITIONS)}; for cpu-random "
                            f"{' '.join(base_conditions('cpu-random'))})")
    which.add_argument("--presets", nargs="+", default=None, metavar="PRESET",
                       help="run these presets as they are instead, each a condition of its own (e.g. the "
                            "paper's: 1-teacher 2-teacher 4-teacher no-curriculum no-bc random-teacher trace-bc)")
    parser.add_argument("--list-conditions", action="store_true",
                        help="print each condition and its overrides, run nothing")
    parser.add_argument("--seeds", default=DEFAULT_SEEDS, help=f"seeds, e.g. 0-4 or 0,2,7 (default: {DEFAULT_SEEDS})")
    parser.add_argument("--env-steps", type=int, default=None,
                        help="budget per run in env steps, teachers' and student's together (default: none, "
                             "every run runs its config's episodes)")
    parser.add_argument("--vary", default=None, metavar="KEY=V1,V2,...",
                        help="run each condition once per value of KEY, each a condition of its own named "
                             "CONDITION+LEAF=VALUE (e.g. --conditions 1x4 --vary game.start_noise=0.1,0.5: "
                             "1x4+start_noise=0.1 and 1x4+start_noise=0.5)")
    parser.add_argument("--override", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help="more overrides for every condition, after the condition's own (one or more, "
                             "repeatable: --override a=1 b=2 --jobs 1 --override c=3)")
    parser.add_argument("--results", default=None, metavar="DIR",
                        help="commit each finished run's small files to DIR/CONDITION/seedK and count a run "
                             "finished there as done; 'none' for no results (default: the base's study folder, "
                             f"{', '.join(f'{b}: {d}' for b, d in STUDY_RESULTS.items())}, when no --override, "
                             "--vary, --env-steps or --presets changes the runs; else none)")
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


def chosen_conditions(args: argparse.Namespace) -> list[Condition]:
    """The conditions the options name: whole presets, or the study's (all by default), each
    once per ``--vary`` value."""
    if args.presets is not None:
        if args.base is not None:
            raise SweepError("--base is for --conditions; --presets runs each preset as it is")
        conditions = preset_conditions(args.presets)
    else:
        names = args.conditions or base_conditions(args.base or DEFAULT_BASE)
        try:
            conditions = [study_condition(name) for name in names]
        except KeyError as error:
            raise SweepError(error.args[0]) from None
    if args.vary is None:
        return conditions
    try:
        return varied(conditions, args.vary)
    except ValueError as error:
        raise SweepError(str(error)) from None


def results_folder(args: argparse.Namespace) -> Path | None:
    """Where the runs are committed: ``--results``, else the base's study folder when the runs
    are the study's (no ``--presets``, ``--vary``, ``--override`` or ``--env-steps``), else nowhere."""
    if args.results == NO_RESULTS:
        return None
    if args.results is not None:
        return Path(args.results)
    if args.presets is not None or args.vary is not None or args.override or args.env_steps is not None:
        return None
    folder = STUDY_RESULTS.get(args.base or DEFAULT_BASE)
    return None if folder is None else REPO / folder


def _ray_options(args: argparse.Namespace):
    """The Ray backend's options; its module is imported only here, so the core install (without
    Ray) runs the local backend."""
    try:
        from benchmarks.study.ray_backend import RayOptions
    except ImportError as error:
        raise SweepError(f"--backend ray needs Ray ({error}); install it with pip install -e \".[ray]\"") from None
    options = RayOptions(address=args.address, cpus_per_run=args.cpus_per_run,
                         gpus_per_run=args.gpus_per_run, retries=args.retries)
    options.validate()
    return options


def _run_locally(jobs: Sequence[Job], workers: int, resume_supported: bool,
                 runner: Runner | None = None,
                 on_finished: Callable[[Job], None] | None = None) -> list[RunReport]:
    def done(job: Job, code: int, error: str) -> None:
        print(f"FAILED  {job.name}: {error}" if error else f"done  {job.name}")
        if not error and on_finished is not None:
            on_finished(job)

    result = run_sweep(
        jobs, runner or SubprocessRunner(), workers=workers, resume_supported=resume_supported,
        on_start=lambda job, how: print(f"queued  {job.name} ({how}), log {job.log}"),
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


def committer(source: Source) -> Callable[[Job], None]:
    """What the sweep calls on each finished run: copy its small files to its results folder
    (``committed.publish``), then delete its checkpoints but the newest (``drop_older_checkpoints``).
    A copy that fails is reported and left to the next invocation, which copies every finished
    run not yet committed before it runs anything; its checkpoints stay until it is committed."""
    def commit(job: Job) -> None:
        if job.results is None:
            return
        try:
            publish(job, source)
        except (UserError, OSError) as error:
            print(f"error: {job.name} finished, but its results were not committed: {error}; "
                  f"the next run of this command commits them", file=sys.stderr)
            return
        print(f"commit  {job.name} to {job.results}")
        try:
            drop_older_checkpoints(job)
        except OSError as error:
            print(f"warning: {job.name}: its older checkpoints were not deleted: {error}", file=sys.stderr)

    return commit


def main(argv: list[str] | None = None) -> int:
    """Exit 0 when every run finished, 1 when one failed, 130 when stopped, 2 on a bad option or
    folder (one ``error:`` line, and nothing written before the check)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    on_ray = args.backend == "ray"
    try:
        conditions = chosen_conditions(args)
        if args.list_conditions:
            print(listing(conditions, None if args.presets is not None else args.base or DEFAULT_BASE))
            return 0
        if args.out is None:
            raise SweepError("--out is required (the sweep folder)")
        if not on_ray and args.address is not None:
            raise SweepError("--address is for --backend ray")
        check_jobs(args.jobs)
        ray_options = _ray_options(args) if on_ray else None
        # Ray workers on other nodes read the run folders by path: never relative to this shell.
        out = Path(args.out).resolve() if on_ray else Path(args.out)
        _check_out(out)
        results = results_folder(args)
        base = args.base or DEFAULT_BASE
        jobs = plan(out, conditions, parse_seeds(args.seeds), args.override, args.env_steps, base=base,
                    results=results.resolve() if on_ray and results is not None else results)
        record = {
            "commands": [shlex.join(["python", "-m", "benchmarks.study.sweep", *argv])],
            "base": None if args.presets is not None else base,
            "conditions": [condition.name for condition in conditions],
            "condition_overrides": {condition.name: list(condition.overrides) for condition in conditions},
            "overrides": list(args.override), "env_steps": args.env_steps,
            "results": None if results is None else str(results),
            "seeds": sorted({job.seed for job in jobs}), "jobs": args.jobs, "backend": args.backend,
        }
        check_invocation(out, record)
        states = {job: job_state(job) for job in jobs}
    except (SweepError, UserError, ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.dry_run:
        for job in jobs:
            print(f"{states[job]:>10}  {shlex.join(job.command())}")
        return 0
    source = git_source()
    record.update(started=datetime.datetime.now().isoformat(timespec="seconds"),
                  git_commit=source.commit, git_dirty=source.dirty, machine=machine())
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
        return _run(jobs, args, out, record, ray_options, committer(source))
    finally:
        lock.release()


def _run(jobs: Sequence[Job], args: argparse.Namespace, out: Path, record: dict, ray_options,
         commit: Callable[[Job], None]) -> int:
    """The sweep, under its lock: the run folders are read again (another driver may have just
    ended), the invocation recorded, the finished runs not yet committed committed, the runs run."""
    on_ray = args.backend == "ray"
    try:
        states = {job: job_state(job) for job in jobs}
        check_not_in_use(jobs, states)
        record_invocation(out, record)
    except (SweepError, UserError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for job in jobs:
        if states[job] == "finished":
            commit(job)
    # A Ray retry resumes, so the Ray backend always asks whether the trainer can.
    resume_supported = (on_ray or "unfinished" in states.values()) and train_supports_resume()
    at_once = "as many at a time as Ray's resources allow" if on_ray else f"{args.jobs} at a time"
    done = sum(state in ("finished", COMMITTED) for state in states.values())
    committed = sum(state == COMMITTED for state in states.values())
    budget = "each config's episodes" if record["env_steps"] is None else f"budget {record['env_steps']:,} env steps"
    print(f"sweep: {len(jobs)} runs ({done} finished, {committed} of them committed), {budget}, {at_once}, "
          f"overrides: {' '.join(record['overrides']) or 'none'}, results: {record['results'] or 'none'}")
    signal.signal(signal.SIGTERM, _interrupt)
    if signal.getsignal(signal.SIGHUP) != signal.SIG_IGN:  # under nohup, a closed terminal stops nothing
        signal.signal(signal.SIGHUP, _interrupt)
    try:
        if on_ray:
            from benchmarks.study.ray_backend import run_sweep_ray

            reports = run_sweep_ray(jobs, ray_options, resume_supported=resume_supported, on_finished=commit)
        else:
            reports = _run_locally(jobs, args.jobs, resume_supported, on_finished=commit)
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
        print(f"  failed: {report.job.name} ({report.error}), see {report.job.log}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
