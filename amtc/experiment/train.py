"""Train n TD3 teachers and a goal-conditioned TD3 student with behaviour cloning.

The algorithm (``docs/method.md``), as the loop below runs it:

1. ``num_envs`` games are collected in lock-step by a TorchRL ``Collector``; every turn, each
   game's acting agent (teacher ``k`` or the student) acts with its exploration policy.
2. Rows are cut into complete trials (:class:`amtc.learning.trials.TrialAssembler`): teacher transitions get
   the trial's sparse reward on their last, terminal step; student transitions are terminal on
   success and truncated on time-out; the teacher's trace is relabelled with its goal.
3. Algorithm 1: for every trial that ended, one update of the teacher who set its goal and one of
   the student (``td3.gradient_steps`` gradient steps each), so the number of goals and student
   updates per episode is the same for every teacher count. The student's actor loss adds the
   BC term (``bc.target``: ``policy`` or ``trace``, weight ``bc.weight``).
4. Every ``eval.every_episodes`` episodes the student is evaluated without noise on the held-out
   goals and the test goals; one row goes to ``metrics.csv`` and TensorBoard. Every trial of
   every finished episode goes to ``trials.csv`` (:mod:`amtc.runs.trial_log`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import signal
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensorboard.compat.proto.event_pb2 import Event, SessionLog
from torchrl.record.loggers import TensorboardLogger
from tqdm import tqdm

from amtc.envs.rules import STUDENT_PHASE, TEACHER_PHASE
from amtc.experiment.builders import (
    EVAL_SET_TITLES,
    check_replay_memory,
    evaluate,
    make_agents,
    make_buffers,
    make_env,
    make_eval_pool,
    make_eval_sets,
    make_hard_set,
    make_n_step,
    make_policies,
    make_relabeller,
    reads_maps,
    run_world,
)
from amtc.experiment.checkpoint import (
    CheckpointError,
    LoadedCheckpoint,
    check_same_config,
    load_checkpoint,
    save_checkpoint,
    set_aside,
)
from amtc.experiment.final_attempts import write_final_attempts
from amtc.experiment.train_state import TrainState, end_reached
from amtc.learning.hindsight import HindsightRelabeller
from amtc.learning.n_step import NStep
from amtc.learning.replay import BatchSampler, load_buffer_state_dict, without_maps
from amtc.learning.td3 import TD3Agent
from amtc.learning.trials import Trial, TrialAssembler
from amtc.rollout.collector import make_collector
from amtc.rollout.policy import CurriculumPolicy
from amtc.rollout.rows import STUDENT_GROUP, teacher_group
from amtc.runs.config import resolve_device, save_config, with_world_import
from amtc.runs.run_dir import HARD_COLUMNS, RunDir
from amtc.runs.sections import Config, ConfigError
from amtc.runs.trial_log import TrialLog

logger = logging.getLogger("amtc.train")

TURNS_PER_BATCH = 32
"""Turns each game takes per collector batch."""

EXTENSIBLE_KEYS = ("episodes",)
"""The one config key a resumed run may change: its length (``--resume DIR episodes=N``)."""


def store(trial: Trial, buffers: dict, relabeller: HindsightRelabeller | None, maps: bool,
          drives: bool = False, n_step: NStep | None = None) -> None:
    """A finished trial into the buffers: the teacher's transitions and trace, the student's
    attempt and its hindsight copies, and with ``drives`` the teacher's drive as student
    transitions and their copies; without their maps when the networks read none. With
    ``n_step``, the student's transitions are stored in their n-step form."""
    keep = (lambda transitions: transitions) if maps else without_maps
    attempts = [keep(trial.student)]
    if trial.teacher is not None:
        group = teacher_group(trial.record.teacher_index)
        if group in buffers:
            buffers[group].extend(keep(trial.teacher))
        buffers["trace"].extend(keep(trial.trace))
        if drives:
            attempts.append(keep(relabeller.drive(trial.teacher, trial.student)))
    for attempt in attempts:
        buffers[STUDENT_GROUP].extend(attempt if n_step is None else n_step.attempt(attempt))
        if relabeller is not None and relabeller.k:
            copies = relabeller.relabel(attempt)
            buffers[STUDENT_GROUP].extend(copies if n_step is None else n_step.copies(attempt, copies))


def timed(batches: Iterable, state: TrainState, phase: str) -> Iterator:
    """The items of ``batches``, the time spent producing each added to ``state``'s ``phase``."""
    iterator = iter(batches)
    while True:
        with state.timing(phase):
            item = next(iterator, None)
        if item is None:
            return
        yield item


def update(agent: TD3Agent, buffer: BatchSampler, steps: int, trace_buffer: BatchSampler | None = None
           ) -> dict[str, float]:
    """``steps`` gradient steps of one agent, once its buffer holds a batch (the buffers as
    :class:`amtc.learning.replay.BatchSampler` s, or anything with ``sample``, ``batch_size`` and ``len``)."""
    losses: dict[str, float] = {}
    if len(buffer) < buffer.batch_size:
        return losses
    for _ in range(steps):
        bc_batch = trace_buffer.sample() if agent.needs_bc_batch else None
        losses.update(agent.update(buffer.sample(), bc_batch=bc_batch))
    return losses


def purge_tensorboard_after(tb: TensorboardLogger, episode: int) -> None:
    """Hide the scalars a killed run logged after its checkpoint; the resumed run logs them again.

    TensorBoard drops earlier events at or past the step of a session-start event (what
    ``SummaryWriter(purge_step=...)`` writes).
    """
    tb.experiment.file_writer.add_event(
        Event(step=episode + 1, session_log=SessionLog(status=SessionLog.START))
    )


def evaluation_line(episode: int, results: dict) -> str:
    """One log line per evaluation: the success rate and final distance of each set."""
    parts = [f"{EVAL_SET_TITLES[name]} success {result.success_rate:.3f} "
             f"(final distance {result.final_distance:.2f} m)" for name, result in results.items()]
    return f"episode {episode}: " + ", ".join(parts)


class _StopRequest:
    """Turns SIGINT, SIGTERM and SIGHUP into a flag read between batches, so the run stops at a
    clean point, with a checkpoint: Ctrl-C, what Slurm, Kubernetes, systemd and ``docker stop``
    send, a closed terminal, and the signal a sweep's trainer gets when its driver dies. A
    SIGHUP that is ignored (``nohup``) stays ignored."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self):
        self.requested = False
        self._previous = {}

    def __enter__(self):
        for number in self.SIGNALS:
            if number == signal.SIGHUP and signal.getsignal(number) == signal.SIG_IGN:
                continue
            self._previous[number] = signal.signal(number, self._handle)
        return self

    def _handle(self, signum, frame):
        self.requested = True
        logger.warning("interrupt received (%s): finishing this batch, then saving a checkpoint",
                       signal.Signals(signum).name)

    def __exit__(self, *exc):
        for number, previous in self._previous.items():
            signal.signal(number, signal.SIG_DFL if previous is None else previous)  # None: set in C
        return False


def _build(config: Config, device, cleanup: contextlib.ExitStack):
    """The env, agents, buffers and held-out, test and harder goals of a run. A value the env or a network
    rejects (a layout that cannot be drawn, a kernel that does not fit the map) is a
    ``ConfigError``: a new run meets it before its folder exists."""
    try:
        buffers = make_buffers(config)
        check_replay_memory(config, list(buffers))
        env = make_env(config)
        cleanup.callback(env.close)
        agents = make_agents(config, device)
        eval_sets = make_eval_sets(config, test=True)
        hard_set = make_hard_set(config)
        eval_pool = make_eval_pool(config)
        cleanup.callback(eval_pool.close)
    except ValueError as error:
        if isinstance(error, ConfigError):
            raise
        raise ConfigError(f"the run cannot be built from this config: {error}") from error
    return env, agents, buffers, eval_sets, hard_set, eval_pool


def _resume_point(run: RunDir, episodes: int | None) -> tuple[Config, LoadedCheckpoint | None]:
    """The config and checkpoint a resumed run continues from; no checkpoint when it is finished.

    The config must be the checkpoint's, but for ``episodes`` (from the argument or an edited
    ``config.yaml``): that extends a run, and is saved in ``config.yaml``.
    """
    loaded = load_checkpoint(run)
    config = run.config if episodes is None else dataclasses.replace(run.config, episodes=episodes)
    check_same_config(config, loaded, allowed=EXTENSIBLE_KEYS)
    done, steps = loaded.data["state"]["episodes"], loaded.data["state"]["env_steps"]
    if end_reached(config, done, steps):
        if config.episodes != loaded.data["config"]["episodes"]:
            raise CheckpointError(
                f"episodes={config.episodes} does not extend the run: it has reached its end "
                f"(episodes={config.episodes}, env_steps={config.env_steps}) with {done} episodes"
            )
        logger.info("%s finished after %d episodes; nothing to do. To train on: "
                    "python -m amtc.train --resume %s episodes=N (N > %d)", run.path, done, run.path, done)
        return config, None
    set_aside(loaded.rejected)
    if config != run.config:
        logger.info("extending %s to %d episodes", run.path, config.episodes)
        save_config(config, run.config_path)
        run.config = config
    return config, loaded


def train(config: Config | None, out: str | Path, resume: bool = False,
          episodes: int | None = None) -> tuple[Path, bool]:
    """Run (or with ``resume``, continue) training; returns the run folder and whether it finished.

    ``episodes`` (resume only) extends the run to that many episodes. A resumed run that has
    finished changes nothing and returns at once. Everything the config decides is built before
    a new run's folder is made, so a bad value leaves no folder behind. The env, its worker
    processes and the folder's lock are released however the run ends.
    """
    finished = False
    with contextlib.ExitStack() as cleanup:
        run = _start(config, out, resume, episodes, cleanup)
        if run is None:
            return Path(out), True
        state = run.state
        with _StopRequest() as stop_request:
            for batch in timed(run.collector, state, "collect"):
                trials = run.store(batch)
                if not state.warming_up:
                    with state.timing("update"):
                        run.learners.update(trials, state)
                run.count_episodes(batch)
                finished = end_reached(run.config, state.episodes, state.env_steps)
                if state.episodes >= state.next_eval or finished:
                    run.evaluate_and_log(finished)
                if state.episodes >= state.next_checkpoint or finished or stop_request.requested:
                    run.checkpoint(finished)
                run.show_progress()
                if finished or stop_request.requested:
                    break
    state.wall_time = time.perf_counter() - run.started
    logger.info("time %s", state.time_split())
    return run.folder.path, finished


@dataclass
class Learners:
    """The agents that learn, the samplers of their replay buffers and their gradient steps per
    update: Algorithm 1's updates, one of the teacher who set each finished trial's goal and one
    of the student, counted per trial."""

    agents: dict[str, TD3Agent]
    samplers: dict[str, BatchSampler]
    teacher_steps: int
    student_steps: int

    @classmethod
    def make(cls, config: Config, agents: dict[str, TD3Agent], buffers: dict) -> Learners:
        student_steps = config.td3.student_gradient_steps or config.td3.gradient_steps
        return cls(agents, {group: BatchSampler(buffer) for group, buffer in buffers.items()},
                   config.td3.gradient_steps, student_steps)

    def update(self, trials: list[Trial], state: TrainState) -> None:
        """The updates of ``trials``, their losses and gradient steps counted in ``state``."""
        for trial in trials:
            teacher = teacher_group(trial.record.teacher_index)
            jobs = [(teacher, "teacher", None, self.teacher_steps)] if teacher in self.agents else []
            jobs.append((STUDENT_GROUP, "student", self.samplers.get("trace"), self.student_steps))
            for group, role, trace, steps in jobs:
                losses = update(self.agents[group], self.samplers[group], steps, trace)
                for key, value in losses.items():
                    state.losses[f"{role}_{key}"].append(value)
                if losses:
                    state.gradient_steps += steps


@dataclass
class _Run:
    """What a run holds from one batch to the next, and the loop's steps on it."""

    config: Config
    folder: RunDir
    device: torch.device
    env: Any
    agents: dict[str, TD3Agent]
    buffers: dict
    learners: Learners
    eval_sets: dict
    hard_set: dict
    eval_pool: Any
    assembler: TrialAssembler
    trial_log: TrialLog
    relabeller: HindsightRelabeller | None
    n_step: NStep | None
    maps: bool
    state: TrainState
    policy: CurriculumPolicy
    collector: Any
    tb: TensorboardLogger | None
    bar: Any
    started: float = 0.0

    def store(self, batch) -> list[Trial]:
        """Count the batch's turns, cut it into finished trials and store them (:func:`store`)."""
        state, config = self.state, self.config
        state.env_steps += batch.numel()
        state.teacher_steps += int((batch["phase"] == TEACHER_PHASE).sum())
        state.student_steps += int((batch["phase"] == STUDENT_PHASE).sum())
        with state.timing("store"):
            trials = self.assembler.add(batch)
            for trial in trials:
                store(trial, self.buffers, self.relabeller, self.maps, drives=config.her.traces, n_step=self.n_step)
                state.record(trial, config.game.curriculum)
            self.trial_log.add(trials, state.episodes, state.env_steps)
        return trials

    def count_episodes(self, batch) -> None:
        """The episodes the batch ended, and the end of the warm-up (the policies start exploring)."""
        state = self.state
        done = int(batch["next", "episode_done"].sum())
        state.episodes += done
        self.bar.update(done)
        state.wall_time = time.perf_counter() - self.started
        if state.warming_up and state.episodes >= self.config.collector.warmup_episodes:
            state.warming_up = False
            self.policy.policies = make_policies(self.config, self.agents, explore=True)

    def evaluate_and_log(self, finished: bool) -> None:
        """The noise-free evaluation (and at the end the harder set and the final attempts), its
        metrics row in ``metrics.csv``, TensorBoard and the log."""
        state, config = self.state, self.config
        every = config.eval.every_episodes
        state.next_eval = (state.episodes // every + 1) * every
        with state.timing("eval"):
            actor = self.agents[STUDENT_GROUP].actor
            results = evaluate(actor, self.eval_sets, config, self.device, pool=self.eval_pool, contacts=finished)
            if finished:
                results.update(evaluate(actor, self.hard_set, config, self.device, contacts=True,
                                        max_steps=config.eval.hard_max_steps))
                write_final_attempts(self.folder.final_attempts_path, {**self.eval_sets, **self.hard_set}, results)
        state.wall_time = time.perf_counter() - self.started
        state.last_success = results["train"].success_rate
        logger.info("%s", evaluation_line(state.episodes, results))
        row = state.metrics_row(results)
        self.folder.metrics.append(row)
        state.losses.clear()
        if self.tb is not None:
            for key, value in row.items():
                if key != "episode" and value is not None:
                    self.tb.log_scalar(key, float(value), step=state.episodes)

    def checkpoint(self, finished: bool) -> None:
        """A checkpoint of everything the run needs to go on exactly."""
        state = self.state
        every = self.config.log.checkpoint_every_episodes
        state.next_checkpoint = (state.episodes // every + 1) * every
        with state.timing("checkpoint"):
            save_checkpoint(self.folder, state, self.agents, self.buffers, self.env, self.assembler, self.policy,
                            self.trial_log, finished=finished)

    def show_progress(self) -> None:
        state = self.state
        self.bar.set_postfix(success="-" if math.isnan(state.last_success) else f"{state.last_success:.2f}",
                             steps_per_s=f"{state.env_steps / max(state.wall_time, 1e-9):.0f}")


def _start(config: Config | None, out: str | Path, resume: bool, episodes: int | None,
           cleanup: contextlib.ExitStack) -> _Run | None:
    """Everything a run needs, built from its config (a new run's folder made only once all of it
    is), and restored from the newest checkpoint when resuming; None when a resumed run had
    already finished."""
    if resume:
        folder = RunDir.open(out)
        cleanup.callback(folder.close)
        config, loaded = _resume_point(folder, episodes)
        if loaded is None:
            return None
        checkpoint = loaded.data
    else:
        if episodes is not None:
            raise ValueError("episodes extends a resumed run; a new run takes it in its config")
        RunDir.check_new(out)
        config, checkpoint = with_world_import(config), None
    device = resolve_device(config)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    env, agents, buffers, eval_sets, hard_set, eval_pool = _build(config, device, cleanup)
    if not resume:
        folder = RunDir.create(out, config)
        cleanup.callback(folder.close)
    maps = reads_maps(config)
    assembler = TrialAssembler(config.collector.num_envs, keep_maps=maps, world=run_world(config))
    trial_log = TrialLog(folder.trials, config.collector.num_envs)
    state = TrainState(config.game.n_teachers, warming_up=config.collector.warmup_episodes > 0,
                       next_eval=config.eval.every_episodes, next_checkpoint=config.log.checkpoint_every_episodes)
    if checkpoint is not None:
        state = _restore(checkpoint, folder, agents, buffers, env, assembler, trial_log)
    policy = CurriculumPolicy(make_policies(config, agents, explore=not state.warming_up),
                              config.game.n_teachers, device=device)
    collector = make_collector(env, policy, frames_per_batch=config.collector.num_envs * TURNS_PER_BATCH)
    cleanup.callback(collector.shutdown)
    if checkpoint is not None:
        policy.load_memory_state_dict(checkpoint["exploration_memory"])
        torch.set_rng_state(checkpoint["torch_rng"])  # after the collector's own start-up draws
    tb = TensorboardLogger(exp_name="", log_dir=str(folder.tensorboard)) if config.log.tensorboard else None
    if tb is not None and checkpoint is not None:
        purge_tensorboard_after(tb, state.episodes)
    bar = tqdm(total=config.episodes, initial=state.episodes, unit="episode", disable=not config.log.progress_bar)
    cleanup.callback(bar.close)
    return _Run(config=config, folder=folder, device=device, env=env, agents=agents, buffers=buffers,
                learners=Learners.make(config, agents, buffers), eval_sets=eval_sets, hard_set=hard_set,
                eval_pool=eval_pool, assembler=assembler, trial_log=trial_log, relabeller=make_relabeller(config),
                n_step=make_n_step(config), maps=maps, state=state, policy=policy,
                collector=collector, tb=tb, bar=bar, started=time.perf_counter() - state.wall_time)


def _restore(checkpoint: dict, folder: RunDir, agents: dict, buffers: dict, env, assembler: TrialAssembler,
             trial_log: TrialLog) -> TrainState:
    """The learners, buffers, games and logs of ``checkpoint`` back in place; the run folder's
    tables cut back to it. Returns its counters."""
    for group, agent in agents.items():
        agent.load_state_dict(checkpoint["agents"][group])
    for group, buffer in buffers.items():
        load_buffer_state_dict(buffer, checkpoint["buffers"][group])
    env.load_state_dict(checkpoint["env"])
    assembler.load_state_dict(checkpoint["assembler"])
    trial_log.load_state_dict(checkpoint.get("trial_log"))
    state = TrainState.from_state_dict(checkpoint["state"])
    folder.metrics.truncate_after(state.episodes)
    folder.metrics.clear(HARD_COLUMNS)
    folder.final_attempts_path.unlink(missing_ok=True)
    folder.trials.truncate_after(state.episodes)
    logger.info("resuming %s after episode %d", folder.path, state.episodes)
    return state
