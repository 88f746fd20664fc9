"""Train n TD3 teachers and a goal-conditioned TD3 student with behaviour cloning.

``python -m amtc.train [--config PRESET_OR_PATH] [key=value ...] [--out DIR]``

The algorithm (DESIGN.md section 1), as the loop below runs it:

1. ``num_envs`` games are collected in lock-step by a TorchRL ``Collector``; every turn, each
   game's acting agent (teacher ``k`` or the student) acts with its exploration policy.
2. Rows are cut into complete trials (:class:`amtc.data.TrialAssembler`): teacher transitions get
   the trial's sparse reward on their last, terminal step; student transitions are terminal on
   success and truncated on time-out; the teacher's trace is relabelled with its goal.
3. Algorithm 1: for every trial that ended, one update of the teacher who set its goal and one of
   the student (``td3.gradient_steps`` gradient steps each), so the number of goals and student
   updates per episode is the same for every teacher count. The student's actor loss adds the
   BC term (``bc.target``: ``policy`` or ``trace``, weight ``bc.weight``).
4. Every ``eval.every_episodes`` episodes the student is evaluated without noise on the held-out
   goals; one row goes to ``metrics.csv`` and TensorBoard.
"""

from __future__ import annotations

import argparse
import collections
import logging
import math
import signal
import sys
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import torch
from tensorboard.compat.proto.event_pb2 import Event, SessionLog
from torchrl.record.loggers import TensorboardLogger
from tqdm import tqdm

from amtc.agents import TD3Agent, TD3Hyperparameters, make_agent
from amtc.car import ACTION_HIGH, ACTION_LOW
from amtc.collection import STUDENT_GROUP, CurriculumPolicy, UniformPolicy, make_collector, teacher_group
from amtc.config import Config, config_to_dict, load_config, preset_names, resolve_device
from amtc.data import Trial, TrialAssembler, buffer_state_dict, load_buffer_state_dict, make_buffer
from amtc.evaluation import EvalResult, evaluate_student, make_eval_cases
from amtc.layouts import RandomLayout
from amtc.models import PRESETS, NetworkConfig
from amtc.run_dir import RunDir, atomic_torch_save
from amtc.torchrl_env import TeacherStudentBatchEnv

logger = logging.getLogger("amtc.train")

TURNS_PER_BATCH = 32
"""Turns each game takes per collector batch."""


def _config_keys_help() -> str:
    """Every config key with its value in the default preset, one per line, for ``--help``."""
    def flatten(data: dict, prefix: str = ""):
        for key, value in data.items():
            if isinstance(value, dict):
                yield from flatten(value, f"{prefix}{key}.")
            else:
                yield f"  {prefix}{key}={'null' if value is None else value}"
    return "\n".join(flatten(config_to_dict(load_config(None))))


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m amtc.train",
        description="Train teachers and a student (Adversarial Multi-Teacher Curriculum Design).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"presets: {', '.join(preset_names())}\n\n"
               "overrides: dotted keys, e.g. td3.lr=1e-3 game.n_teachers=2 bc.target=trace;\n"
               "the keys, with their values in the default preset (amtc/config.py documents them):\n"
               + _config_keys_help(),
    )
    parser.add_argument("--config", default=None, help="a preset name or a YAML file (default: default)")
    parser.add_argument("--out", default=None, help="run folder (default: runs/<preset>-seed<seed>)")
    parser.add_argument("--resume", default=None, metavar="RUN_DIR",
                        help="continue a stopped run from its newest checkpoint")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    return parser.parse_args(argv)


# Building blocks ------------------------------------------------------------------------------


def game_kwargs(config: Config) -> dict:
    game = config.game
    layout = RandomLayout(n_boxes=game.n_boxes, gap=game.box_gap) if game.layout == "random" else game.layout
    kwargs = dict(
        n_teachers=game.n_teachers, goals_per_teacher=game.goals_per_teacher,
        teacher_steps=game.teacher_steps, student_steps=game.student_steps,
        success_radius=game.success_radius, layout=layout,
        student_success_reward=game.student_success_reward,
        student_failure_reward=game.student_failure_reward,
        teacher_success_reward=game.teacher_success_reward,
        teacher_failure_reward=game.teacher_failure_reward,
    )
    if game.goal_offset is not None:
        kwargs["goal_offset"] = tuple(game.goal_offset)
    return kwargs


def make_env(config: Config) -> TeacherStudentBatchEnv:
    return TeacherStudentBatchEnv(
        config.collector.num_envs, curriculum=config.game.curriculum, seed=config.seed,
        processes=config.collector.processes, **game_kwargs(config),
    )


def make_network(config: Config) -> NetworkConfig:
    preset = PRESETS[config.network.preset]
    changes = {}
    for key, name in (("conv_channels", "conv_channels"), ("kernels", "kernel_sizes"),
                      ("strides", "strides"), ("head", "head_hidden"), ("map_pool", "map_pool"),
                      ("car_frame", "car_frame")):
        value = getattr(config.network, key)
        if value is not None:
            changes[name] = tuple(value) if isinstance(value, (list, tuple)) else value
    return NetworkConfig(**{**preset.__dict__, **changes})


def make_agents(config: Config, device: torch.device) -> dict[str, TD3Agent]:
    """One TD3 agent per learning group: ``teacher_{k}`` (unless teachers do not learn) and ``student``."""
    td3 = config.td3
    hyper = TD3Hyperparameters(
        gamma=td3.gamma, tau=td3.tau, policy_noise=td3.policy_noise, noise_clip=td3.noise_clip,
        policy_delay=td3.policy_delay, actor_lr=td3.lr, critic_lr=td3.lr,
        exploration_sigma=td3.exploration_sigma, exploration_correlation=td3.exploration_correlation,
    )
    network = make_network(config)
    agents: dict[str, TD3Agent] = {}
    if config.game.curriculum == "teachers":
        for k in range(config.game.n_teachers):
            agents[teacher_group(k)] = make_agent(
                state_dim=7, map_channels=2, network=network, hyperparameters=hyper, device=device
            )
    use_bc = config.bc.weight > 0 and config.game.curriculum != "none"
    teacher_actors = [agents[teacher_group(k)].actor for k in range(config.game.n_teachers)] \
        if config.game.curriculum == "teachers" else []
    agents[STUDENT_GROUP] = make_agent(
        state_dim=9, map_channels=3, network=network, hyperparameters=hyper,
        bc_target=config.bc.target if use_bc else None, bc_weight=config.bc.weight,
        teacher_actors=teacher_actors, device=device,
    )
    return agents


def make_policies(config: Config, agents: dict[str, TD3Agent], explore: bool) -> dict:
    """The collection policy of every group: uniform random during warm-up and for random teachers."""
    uniform = UniformPolicy(ACTION_LOW, ACTION_HIGH)
    policies = {}
    for k in range(config.game.n_teachers):
        group = teacher_group(k)
        policies[group] = agents[group].exploration_policy if explore and group in agents else uniform
    policies[STUDENT_GROUP] = agents[STUDENT_GROUP].exploration_policy if explore else uniform
    return policies


def make_buffers(config: Config) -> dict:
    """A replay buffer per learning group, and the teachers' traces unless there are none."""
    groups = [STUDENT_GROUP]
    if config.game.curriculum == "teachers":
        groups += [teacher_group(k) for k in range(config.game.n_teachers)]
    if config.game.curriculum != "none":
        groups.append("trace")
    return {group: make_buffer(config.td3.buffer_size, config.td3.batch_size) for group in groups}


def make_eval_sets(config: Config) -> dict:
    common = dict(n_boxes=config.game.n_boxes, box_gap=config.game.box_gap,
                  success_radius=config.game.success_radius, max_distance=config.eval.max_goal_distance)
    sets = {"train": make_eval_cases(config.game.layout, config.eval.train_goals, config.eval.seed, **common)}
    if config.eval.racetrack_goals:
        sets["racetrack"] = make_eval_cases("racetrack", config.eval.racetrack_goals, config.eval.seed + 1, **common)
    return sets


# Learning ---------------------------------------------------------------------------------------


def store(trial: Trial, buffers: dict) -> None:
    if trial.teacher is not None:
        group = teacher_group(trial.record.teacher_index)
        if group in buffers:
            buffers[group].extend(trial.teacher)
        buffers["trace"].extend(trial.trace)
    buffers[STUDENT_GROUP].extend(trial.student)


def update(agent: TD3Agent, buffer, steps: int, trace_buffer=None) -> dict[str, float]:
    """``steps`` gradient steps of one agent, once its buffer holds a batch."""
    losses: dict[str, float] = {}
    if len(buffer) < buffer.batch_size:
        return losses
    for _ in range(steps):
        bc_batch = trace_buffer.sample() if agent.needs_bc_batch else None
        losses.update(agent.update(buffer.sample(), bc_batch=bc_batch))
    return losses


def evaluate(actor, eval_sets: dict, config: Config, device) -> dict[str, EvalResult]:
    """The student ``actor`` (no exploration noise) on each held-out set, as the run configures."""
    return {
        name: evaluate_student(actor, cases, max_steps=config.eval.max_steps,
                               success_radius=config.game.success_radius,
                               num_envs=config.collector.num_envs, device=device)
        for name, cases in eval_sets.items()
    }


def _mean(values) -> float | None:
    values = list(values)
    return float(np.mean(values)) if values else None


# The run -------------------------------------------------------------------------------------

CHECKPOINT_FORMAT = 2
CHECKPOINTS_KEPT = 2


@dataclass
class TrainState:
    """Counters and running statistics of a run: what a checkpoint needs besides the learners."""

    n_teachers: int
    episodes: int = 0
    env_steps: int = 0
    teacher_steps: int = 0
    student_steps: int = 0
    gradient_steps: int = 0
    wall_time: float = 0.0
    warming_up: bool = True
    next_eval: int = 0
    next_checkpoint: int = 0
    last_success: float = float("nan")
    student_rewards: collections.deque = field(default_factory=lambda: collections.deque(maxlen=100))
    teacher_rewards: list = field(default_factory=list)
    goal_distances: collections.deque = field(default_factory=lambda: collections.deque(maxlen=100))
    losses: dict = field(default_factory=lambda: collections.defaultdict(list))

    def __post_init__(self):
        if not self.teacher_rewards:
            self.teacher_rewards = [collections.deque(maxlen=100) for _ in range(self.n_teachers)]

    def state_dict(self) -> dict:
        """Plain containers only, so a checkpoint loads whatever module runs as ``__main__``."""
        state = {f.name: getattr(self, f.name) for f in fields(self)}
        state["losses"] = dict(self.losses)
        return state

    @classmethod
    def from_state_dict(cls, state: dict) -> "TrainState":
        restored = cls(**state)
        restored.losses = collections.defaultdict(list, state["losses"])
        return restored

    def record(self, trial: Trial, curriculum: str) -> None:
        self.student_rewards.append(trial.record.student_reward)
        if curriculum != "none":
            self.teacher_rewards[trial.record.teacher_index].append(trial.record.teacher_reward)
        self.goal_distances.append(trial.record.goal_distance)

    def metrics_row(self, results: dict[str, EvalResult]) -> dict:
        train_result, track = results["train"], results.get("racetrack")
        row = {
            "episode": self.episodes, "env_steps": self.env_steps,
            "teacher_env_steps": self.teacher_steps, "student_env_steps": self.student_steps,
            "gradient_steps": self.gradient_steps, "wall_time": round(self.wall_time, 3),
            "success_rate": train_result.success_rate,
            "racetrack_success_rate": track.success_rate if track else None,
            "final_distance": train_result.final_distance,
            "racetrack_final_distance": track.final_distance if track else None,
            "steps_to_goal": None if math.isnan(train_result.steps_to_goal) else train_result.steps_to_goal,
            "student_reward_last100": _mean(self.student_rewards),
            "teacher_reward_last100": _mean(v for q in self.teacher_rewards for v in q),
            "goal_distance": _mean(self.goal_distances),
            "loss_student_actor": _mean(self.losses["student_loss_actor"]),
            "loss_student_critic": _mean(self.losses["student_loss_qvalue"]),
            "loss_bc": _mean(self.losses["student_loss_bc"]),
            "loss_teacher_actor": _mean(self.losses["teacher_loss_actor"]),
            "loss_teacher_critic": _mean(self.losses["teacher_loss_qvalue"]),
        }
        for k, rewards in enumerate(self.teacher_rewards):
            row[f"teacher_{k}_reward_last100"] = _mean(rewards)
        return row


def save_checkpoint(run: RunDir, state: TrainState, agents: dict[str, TD3Agent], buffers: dict,
                    env: TeacherStudentBatchEnv, assembler: TrialAssembler, policy: CurriculumPolicy) -> Path:
    """Everything the run needs to continue exactly, written atomically; older ones pruned."""
    path = run.checkpoint_path(state.episodes)
    atomic_torch_save({
        "format": CHECKPOINT_FORMAT,
        "config": config_to_dict(run.config),
        "state": state.state_dict(),
        "agents": {group: agent.state_dict() for group, agent in agents.items()},
        "buffers": {group: buffer_state_dict(buffer) for group, buffer in buffers.items()},
        "env": env.state_dict(),
        "assembler": assembler.state_dict(),
        "exploration_memory": policy.memory_state_dict(),
        "torch_rng": torch.get_rng_state(),
    }, path)
    kept = sorted(run.checkpoints.glob("episode_*.pt"))
    for old in kept[:-CHECKPOINTS_KEPT]:
        old.unlink()
    return path


def load_checkpoint(run: RunDir) -> dict:
    """The newest checkpoint of a run; a clear error when there is none or it is unreadable."""
    latest = run.latest_checkpoint()
    if latest is None:
        raise FileNotFoundError(f"{run.checkpoints} holds no checkpoint to resume from")
    _, path = latest
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:
        raise ValueError(f"checkpoint {path} is corrupt or unreadable: {error}") from error
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"checkpoint {path} is not a format-{CHECKPOINT_FORMAT} amtc checkpoint")
    return checkpoint


def purge_tensorboard_after(tb: TensorboardLogger, episode: int) -> None:
    """Hide the scalars a killed run logged after its checkpoint; the resumed run logs them again.

    TensorBoard drops earlier events at or past the step of a session-start event (what
    ``SummaryWriter(purge_step=...)`` writes).
    """
    tb.experiment.file_writer.add_event(
        Event(step=episode + 1, session_log=SessionLog(status=SessionLog.START))
    )


class _StopRequest:
    """Turns SIGINT into a flag read between batches, so the run stops at a clean point."""

    def __init__(self):
        self.requested = False

    def __enter__(self):
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        self.requested = True
        logger.warning("interrupt received: finishing this batch, then saving a checkpoint")

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self._previous)
        return False


def train(config: Config | None, out: str | Path, resume: bool = False) -> tuple[Path, bool]:
    """Run (or with ``resume``, continue) training; returns the run folder and whether it finished."""
    if resume:
        run = RunDir.open(out)
        config = run.config
        checkpoint = load_checkpoint(run)
    else:
        run = RunDir.create(out, config)
        checkpoint = None
    device = resolve_device(config)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    env = make_env(config)
    agents = make_agents(config, device)
    buffers = make_buffers(config)
    eval_sets = make_eval_sets(config)
    assembler = TrialAssembler(config.collector.num_envs)
    state = TrainState(config.game.n_teachers, warming_up=config.collector.warmup_episodes > 0,
                       next_eval=config.eval.every_episodes,
                       next_checkpoint=config.log.checkpoint_every_episodes)
    if checkpoint is not None:
        for group, agent in agents.items():
            agent.load_state_dict(checkpoint["agents"][group])
        for group, buffer in buffers.items():
            load_buffer_state_dict(buffer, checkpoint["buffers"][group])
        env.load_state_dict(checkpoint["env"])
        assembler.load_state_dict(checkpoint["assembler"])
        state = TrainState.from_state_dict(checkpoint["state"])
        run.metrics.truncate_after(state.episodes)
        logger.info("resuming %s after episode %d", run.path, state.episodes)
    policy = CurriculumPolicy(make_policies(config, agents, explore=not state.warming_up),
                              config.game.n_teachers, device=device)
    collector = make_collector(env, policy, frames_per_batch=config.collector.num_envs * TURNS_PER_BATCH)
    if checkpoint is not None:
        policy.load_memory_state_dict(checkpoint["exploration_memory"])
        torch.set_rng_state(checkpoint["torch_rng"])  # after the collector's own start-up draws
    tb = TensorboardLogger(exp_name="", log_dir=str(run.tensorboard)) if config.log.tensorboard else None
    if tb is not None and checkpoint is not None:
        purge_tensorboard_after(tb, state.episodes)
    bar = tqdm(total=config.episodes, initial=state.episodes, unit="episode",
               disable=not config.log.progress_bar)
    started = time.perf_counter() - state.wall_time
    finished = False

    with _StopRequest() as stop_request:
        for batch in collector:
            state.env_steps += batch.numel()
            state.teacher_steps += int((batch["phase"] == 0).sum())
            state.student_steps += int((batch["phase"] == 1).sum())
            trials = assembler.add(batch)
            for trial in trials:
                store(trial, buffers)
                state.record(trial, config.game.curriculum)
            if not state.warming_up:
                for trial in trials:
                    group = teacher_group(trial.record.teacher_index)
                    learners = [(group, "teacher", None)] if group in agents else []
                    learners.append((STUDENT_GROUP, "student", buffers.get("trace")))
                    for name, prefix, trace in learners:
                        step_losses = update(agents[name], buffers[name], config.td3.gradient_steps, trace)
                        for key, value in step_losses.items():
                            state.losses[f"{prefix}_{key}"].append(value)
                        if step_losses:
                            state.gradient_steps += config.td3.gradient_steps
            done = int(batch["next", "episode_done"].sum())
            state.episodes += done
            bar.update(done)
            state.wall_time = time.perf_counter() - started
            if state.warming_up and state.episodes >= config.collector.warmup_episodes:
                state.warming_up = False
                policy.policies = make_policies(config, agents, explore=True)
            finished = state.episodes >= config.episodes or (
                config.env_steps is not None and state.env_steps >= config.env_steps)
            if state.episodes >= state.next_eval or finished:
                every = config.eval.every_episodes
                state.next_eval = (state.episodes // every + 1) * every
                results = evaluate(agents[STUDENT_GROUP].actor, eval_sets, config, device)
                state.last_success = results["train"].success_rate
                row = state.metrics_row(results)
                run.metrics.append(row)
                state.losses.clear()
                if tb is not None:
                    for key, value in row.items():
                        if key != "episode" and value is not None:
                            tb.log_scalar(key, float(value), step=state.episodes)
            if state.episodes >= state.next_checkpoint or finished or stop_request.requested:
                every = config.log.checkpoint_every_episodes
                state.next_checkpoint = (state.episodes // every + 1) * every
                save_checkpoint(run, state, agents, buffers, env, assembler, policy)
            bar.set_postfix(success=f"{state.last_success:.2f}",
                            steps_per_s=f"{state.env_steps / max(state.wall_time, 1e-9):.0f}")
            if finished or stop_request.requested:
                break
    bar.close()
    collector.shutdown()
    env.close()
    return run.path, finished


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)
    try:
        if args.resume:
            if args.config or args.overrides or args.out:
                raise ValueError("--resume takes only the run folder; its saved config is used")
            path, finished = train(None, args.resume, resume=True)
        else:
            config = load_config(args.config, overrides=args.overrides)
            out = args.out or f"runs/{Path(args.config or 'default').stem}-seed{config.seed}"
            path, finished = train(config, out)
    except (ValueError, FileNotFoundError, FileExistsError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not finished:
        logger.info("stopped; continue with: python -m amtc.train --resume %s", path)
        return 130
    logger.info("run written to %s", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
