"""The sweep's runs as Ray tasks: on a local Ray instance, or on a cluster that shares the run folders.

Each run is one task that declares its resources (``num_cpus``, ``num_gpus``) and runs
``python -m amtc.train`` in a child process on whichever node Ray picks, its output appended to
the run's log as on one machine. Ray decides how many run at once. The driver (this process)
keeps the sweep's bookkeeping: which runs are finished, which resume, what failed.

A failed attempt (the trainer exits non-zero, its Ray worker dies, its node is lost) is run
again, up to ``retries`` times: with ``--resume`` from the newest checkpoint when the run has
one, else with the run's first command (the trainer starts a run without a checkpoint over
again, under the folder's lock). Ray's own task retries are off, so that every retry resumes
and is reported. A run that still fails is reported with its error; the others go on.

The task is a generator: it yields once when its training process has started (where, which
pid) and once when that process has ended (exit status, the error it printed), so the driver
can print a line when a run really starts rather than when it is queued.
"""

from __future__ import annotations

import functools
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import ray
import ray.cloudpickle
from ray.exceptions import RayError

import benchmarks.study.sweep_errors
from amtc.runs.run_dir import CHECKPOINT_DIR, checkpoint_files
from benchmarks.study.runs import REPO, Job, RunReport, can_resume, pending_runs, short_of_budget
from benchmarks.study.sweep_errors import SweepError, parent_death_signal, trainer_environment, trainer_failure

LOCAL = "local"
"""``ray.init`` address that starts a new local Ray instance sized to this machine."""
STOP_GRACE_S = 60.0
"""How long a stopped run may take to save its checkpoint after SIGINT before it is killed."""
STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
"""The signals on which a trainer saves a checkpoint and stops."""


@dataclass(frozen=True)
class RayOptions:
    """How the sweep uses Ray: the cluster to join, each run's resources, and how often a failed
    run is tried again. ``cpus_per_run=None`` asks for the run's ``collector.processes`` (its
    busy processes: threads are 1 in a sweep)."""

    address: str | None = None
    cpus_per_run: float | None = None
    gpus_per_run: float = 0.0
    retries: int = 2

    def validate(self) -> None:
        if self.cpus_per_run is not None and self.cpus_per_run <= 0:
            raise SweepError(f"--cpus-per-run must be positive, got {self.cpus_per_run}")
        if self.gpus_per_run < 0:
            raise SweepError(f"--gpus-per-run must be >= 0, got {self.gpus_per_run}")
        if self.retries < 0:
            raise SweepError(f"--retries must be >= 0, got {self.retries}")


@dataclass
class Attempt:
    """One run's state on the driver."""

    job: Job
    number: int
    started: float | None = None
    where: str = ""


def connect(address: str | None) -> bool:
    """Join the Ray cluster at ``address`` (or ``RAY_ADDRESS``), or start a local instance.

    Returns whether this call started the connection (and so should shut it down). A process
    that already called ``ray.init`` (a test, a notebook) keeps its own."""
    if ray.is_initialized():
        return False
    # ray.init makes SIGTERM exit at once; this process keeps its own handler (the sweep stops
    # its runs on SIGTERM as on Ctrl-C).
    # A local instance's processes inherit this one's signal dispositions, and Ray cancels a
    # running task with SIGINT: started in the background (SIGINT ignored), its tasks could
    # never be stopped. So they start with SIGINT's default action.
    main_thread = threading.current_thread() is threading.main_thread()
    handlers = {number: signal.getsignal(number) for number in (signal.SIGTERM, signal.SIGINT)} if main_thread else {}
    if handlers.get(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        ray.init(address=address or os.environ.get("RAY_ADDRESS") or LOCAL, log_to_driver=False)
    finally:
        for number, handler in handlers.items():
            if handler is not None:
                signal.signal(number, handler)
    return True


def _prepare_trainer(die_with_worker: Callable[[], None]) -> None:
    """In the training process, before it runs. Ray workers block SIGINT and a child inherits
    the mask: unblock the stop signals, so that a stopped sweep's SIGINT makes the trainer
    checkpoint and exit. And get SIGKILL when the Ray worker that started it dies (Linux), so a
    killed worker never leaves a trainer holding the run folder's lock: the retry that follows
    at once could not take it while a trainer stopping on SIGTERM saved its checkpoint."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    die_with_worker()


def _wait(process: subprocess.Popen) -> int:
    """``process.wait()`` in short slices: Ray cancels a task by raising KeyboardInterrupt in it,
    which only happens while Python code runs, never inside one long blocking wait."""
    while True:
        try:
            return process.wait(timeout=0.5)
        except subprocess.TimeoutExpired:
            pass


def train_on_worker(arguments: list[str], log: str, pythonpath: str, gpus: float):
    """Ray task: run ``python -m amtc.train ARGUMENTS`` on this node, output appended to ``log``.

    Ray points ``CUDA_VISIBLE_DEVICES`` at the GPUs it gave the task; a task given none would see
    every GPU of its node, so its trainer is shown none (``device=auto`` then trains on the CPU).

    Yields ``("started", host, pid)`` then ``("ended", exit status, error line)``. When Ray
    cancels the task (the sweep is stopped) the trainer gets SIGINT, saves a checkpoint and
    exits; it is killed if it takes longer than ``STOP_GRACE_S``."""
    command = [sys.executable, *arguments]
    environment = trainer_environment(dict(os.environ))
    if gpus == 0:
        environment["CUDA_VISIBLE_DEVICES"] = ""
    if os.path.isdir(pythonpath):
        environment["PYTHONPATH"] = os.pathsep.join(p for p in (pythonpath, environment.get("PYTHONPATH", "")) if p)
    host = socket.gethostname()
    Path(log).parent.mkdir(parents=True, exist_ok=True)
    with open(log, "ab") as output:
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
        output.write(f"# {stamp} on {host} (ray): {subprocess.list2cmdline(command)}\n".encode())
        output.flush()
        process = subprocess.Popen(command, stdout=output, stderr=subprocess.STDOUT, env=environment,
                                   preexec_fn=functools.partial(_prepare_trainer,
                                                                parent_death_signal(signal.SIGKILL)))
    try:
        yield ("started", host, process.pid)
        code = _wait(process)
    except KeyboardInterrupt:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        raise
    yield ("ended", code, "" if code == 0 else trainer_failure(code, Path(log)))


# Workers on other nodes need not import this repository's benchmarks package: the task and its
# helpers travel by value; the trainer it starts only needs amtc installed there.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
ray.cloudpickle.register_pickle_by_value(benchmarks.study.sweep_errors)
_train_task = ray.remote(max_retries=0)(train_on_worker)


def _describe(error: RayError) -> str:
    """One line for a task that Ray reports failed: the exception the task raised, or Ray's own
    (a dead worker or node), without Ray's terminal colours."""
    cause = getattr(error, "cause", None)
    if isinstance(cause, BaseException):
        error = cause
    lines = re.sub(r"\x1b\[[0-9;]*m", "", str(error)).strip().splitlines()
    return f"{type(error).__name__}: {lines[0] if lines else ''}".strip()


def _newest_checkpoint(job: Job) -> str:
    checkpoints = checkpoint_files(job.path / CHECKPOINT_DIR)
    return checkpoints[-1][1].name if checkpoints else ""


def run_sweep_ray(jobs: Sequence[Job], options: RayOptions, *, resume_supported: bool,
                  report: Callable[[str], None] = print,
                  on_finished: Callable[[Job], None] | None = None) -> list[RunReport]:
    """Run the jobs not yet finished as Ray tasks; returns a ``RunReport`` per job, in order.

    ``report`` gets one line per run start, end, retry and failure; ``on_finished`` each run that
    ends finished (the sweep commits its results there). On KeyboardInterrupt the
    running tasks are cancelled (each trainer checkpoints on the SIGINT that brings), the driver
    waits for them, and the interrupt is raised again."""
    options.validate()
    finished, todo = pending_runs(jobs, resume_supported)
    reports = {job: RunReport(job, "finished before", 0, None, "", "") for job in finished}
    started_here = connect(options.address)
    live: dict = {}
    first_start: dict[Job, float] = {}

    def elapsed(job: Job) -> float | None:
        return time.monotonic() - first_start[job] if job in first_start else None

    def cpus(job: Job) -> float:
        if options.cpus_per_run is not None:
            return options.cpus_per_run
        return job.config().collector.processes

    def submit(job: Job, command: list[str], number: int) -> None:
        task = _train_task.options(num_cpus=cpus(job), num_gpus=options.gpus_per_run,
                                   name=f"amtc {job.condition or job.preset} seed{job.seed}")
        live[task.remote(command[1:], str(job.log), str(REPO), options.gpus_per_run)] = Attempt(job, number)

    def name(job: Job) -> str:
        return job.name

    def failed(attempt: Attempt, error: str) -> None:
        job = attempt.job
        if attempt.number <= options.retries:
            resume = can_resume(job, resume_supported)
            how = f"from {_newest_checkpoint(job)}" if resume else "from the start"
            report(f"retry   {name(job)} ({error}); attempt {attempt.number + 1} of "
                   f"{options.retries + 1}, {how}")
            submit(job, job.command(resume), attempt.number + 1)
        else:
            report(f"FAILED  {name(job)} after {attempt.number} attempts: {error}; log {job.log}")
            reports[job] = RunReport(job, "FAILED", attempt.number, elapsed(job), attempt.where, error)

    try:
        for job, command, _ in todo:
            submit(job, command, 1)
        report(f"ray: {len(todo)} runs submitted to a cluster of "
               f"{_resources_line(ray.cluster_resources())}")
        if todo:
            for line in placement_warnings(max(cpus(job) for job, _, _ in todo), options.gpus_per_run):
                report(line)
        while live:
            # In slices: a signal (Ctrl-C, SIGTERM) is handled only between them.
            ready, _ = ray.wait(list(live), num_returns=1, timeout=0.5)
            if not ready:
                continue
            generator = ready[0]
            attempt = live[generator]
            try:
                event = ray.get(next(generator))
            except StopIteration:
                del live[generator]
                failed(attempt, "its task ended without its trainer's exit status")
                continue
            except RayError as error:
                del live[generator]
                failed(attempt, _describe(error))
                continue
            if event[0] == "started":
                _, host, pid = event
                attempt.started, attempt.where = time.monotonic(), host
                first_start.setdefault(attempt.job, attempt.started)
                report(f"start   {name(attempt.job)} on {host} (pid {pid}, attempt {attempt.number}), "
                       f"log {attempt.job.log}")
                continue
            _, code, error = event
            del live[generator]
            if code == 0:
                error = short_of_budget(attempt.job)
            if not error:
                report(f"end     {name(attempt.job)} in {time.monotonic() - attempt.started:.0f} s "
                       f"(attempt {attempt.number})")
                reports[attempt.job] = RunReport(attempt.job, "ran", attempt.number, elapsed(attempt.job),
                                                 attempt.where, "")
                if on_finished is not None:
                    on_finished(attempt.job)
            else:
                failed(attempt, error)
    except KeyboardInterrupt:
        for generator in live:
            ray.cancel(generator)
        for generator in live:
            _drain(generator)
        raise
    finally:
        if started_here:
            ray.shutdown()
    return [reports[job] for job in jobs]


def _drain(generator) -> None:
    """Wait for a cancelled task to end (its trainer saving a checkpoint), whatever it ends with."""
    try:
        while True:
            ray.get(next(generator), timeout=STOP_GRACE_S + 10)
    except (StopIteration, RayError):
        pass


def placement_warnings(cpus: float, gpus: float) -> list[str]:
    """A warning when no node of the cluster has what a run asks for: Ray keeps such tasks
    waiting (for a node to join) rather than failing them."""
    nodes = [node.get("Resources", {}) for node in ray.nodes() if node.get("Alive")]
    if any(node.get("CPU", 0) >= cpus and node.get("GPU", 0) >= gpus for node in nodes):
        return []
    largest = max(nodes, key=lambda node: (node.get("CPU", 0), node.get("GPU", 0)), default={})
    return [f"warning: no node has the {cpus:g} CPUs and {gpus:g} GPUs a run asks for (the largest has "
            f"{largest.get('CPU', 0):g} CPUs, {largest.get('GPU', 0):g} GPUs): those runs wait until such "
            f"a node joins; see --cpus-per-run / --gpus-per-run"]


def _resources_line(resources: dict) -> str:
    nodes = sum(1 for key in resources if key.startswith("node:") and not key.startswith("node:__internal"))
    return f"{nodes} node(s), {resources.get('CPU', 0):g} CPUs, {resources.get('GPU', 0):g} GPUs"
