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
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torchrl.record.loggers import TensorboardLogger
from tqdm import tqdm

from amtc.agents import TD3Agent, TD3Hyperparameters, make_agent
from amtc.car import ACTION_HIGH, ACTION_LOW
from amtc.collection import STUDENT_GROUP, CurriculumPolicy, UniformPolicy, make_collector, teacher_group
from amtc.config import Config, config_to_dict, load_config, preset_names, resolve_device
from amtc.data import Trial, TrialAssembler, make_buffer
from amtc.evaluation import EvalResult, evaluate_student, make_eval_cases
from amtc.layouts import RandomLayout
from amtc.models import PRESETS, NetworkConfig
from amtc.run_dir import RunDir, atomic_torch_save
from amtc.torchrl_env import TeacherStudentBatchEnv

logger = logging.getLogger("amtc.train")

TURNS_PER_BATCH = 32
"""Turns each game takes per collector batch."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m amtc.train",
        description="Train teachers and a student (Adversarial Multi-Teacher Curriculum Design).",
        epilog=f"Presets: {', '.join(preset_names())}. Overrides: dotted keys, e.g. td3.lr=1e-3 "
               "game.n_teachers=2 bc.target=trace.",
    )
    parser.add_argument("--config", default=None, help="a preset name or a YAML file (default: default)")
    parser.add_argument("--out", default=None, help="run folder (default: runs/<preset>-seed<seed>)")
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
        **game_kwargs(config),
    )


def make_network(config: Config) -> NetworkConfig:
    preset = PRESETS[config.network.preset]
    changes = {}
    for field, name in (("conv_channels", "conv_channels"), ("kernels", "kernel_sizes"),
                        ("strides", "strides"), ("head", "head_hidden")):
        value = getattr(config.network, field)
        if value is not None:
            changes[name] = tuple(value)
    return NetworkConfig(**{**preset.__dict__, **changes})


def make_agents(config: Config, device: torch.device) -> dict[str, TD3Agent]:
    """One TD3 agent per learning group: ``teacher_{k}`` (unless teachers do not learn) and ``student``."""
    td3 = config.td3
    hyper = TD3Hyperparameters(
        gamma=td3.gamma, tau=td3.tau, policy_noise=td3.policy_noise, noise_clip=td3.noise_clip,
        policy_delay=td3.policy_delay, actor_lr=td3.lr, critic_lr=td3.lr,
        exploration_sigma=td3.exploration_sigma,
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
    size, batch = config.td3.buffer_size, config.td3.batch_size
    buffers = {group: make_buffer(size, batch) for group in [
        *(teacher_group(k) for k in range(config.game.n_teachers)), STUDENT_GROUP, "trace"]}
    return buffers


def make_eval_sets(config: Config) -> dict:
    common = dict(n_boxes=config.game.n_boxes, box_gap=config.game.box_gap,
                  success_radius=config.game.success_radius)
    sets = {"train": make_eval_cases(config.game.layout, config.eval.train_goals, config.eval.seed, **common)}
    if config.eval.racetrack_goals:
        sets["racetrack"] = make_eval_cases("racetrack", config.eval.racetrack_goals, config.eval.seed + 1, **common)
    return sets


# Learning ---------------------------------------------------------------------------------------


def store(trial: Trial, buffers: dict) -> None:
    if trial.teacher is not None:
        buffers[teacher_group(trial.record.teacher_index)].extend(trial.teacher)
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


def evaluate(agents: dict[str, TD3Agent], eval_sets: dict, config: Config, device) -> dict[str, EvalResult]:
    actor = agents[STUDENT_GROUP].actor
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


def train(config: Config, out: str | Path) -> Path:
    device = resolve_device(config)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    run = RunDir.create(out, config)
    env = make_env(config)
    agents = make_agents(config, device)
    buffers = make_buffers(config)
    eval_sets = make_eval_sets(config)
    warming_up = config.collector.warmup_episodes > 0
    policy = CurriculumPolicy(make_policies(config, agents, explore=not warming_up),
                              config.game.n_teachers, device=device)
    collector = make_collector(env, policy, frames_per_batch=config.collector.num_envs * TURNS_PER_BATCH)
    collector.set_seed(config.seed)
    assembler = TrialAssembler(config.collector.num_envs)
    tb = TensorboardLogger(exp_name="", log_dir=str(run.tensorboard)) if config.log.tensorboard else None

    n_teachers = config.game.n_teachers
    student_rewards = collections.deque(maxlen=100)
    teacher_rewards = [collections.deque(maxlen=100) for _ in range(n_teachers)]
    goal_distances = collections.deque(maxlen=100)
    losses: dict[str, list[float]] = collections.defaultdict(list)
    episodes = env_steps = teacher_steps = student_steps = gradient_steps = 0
    next_eval = config.eval.every_episodes
    next_checkpoint = config.log.checkpoint_every_episodes
    started = time.perf_counter()
    bar = tqdm(total=config.episodes, unit="episode", disable=not config.log.progress_bar)
    last_success = float("nan")

    for batch in collector:
        env_steps += batch.numel()
        teacher_steps += int((batch["phase"] == 0).sum())
        student_steps += int((batch["phase"] == 1).sum())
        trials = assembler.add(batch)
        for trial in trials:
            store(trial, buffers)
            record = trial.record
            student_rewards.append(record.student_reward)
            if config.game.curriculum != "none":
                teacher_rewards[record.teacher_index].append(record.teacher_reward)
            goal_distances.append(record.goal_distance)
        if not warming_up:
            for trial in trials:
                group = teacher_group(trial.record.teacher_index)
                if group in agents:
                    for key, value in update(agents[group], buffers[group], config.td3.gradient_steps).items():
                        losses[f"teacher_{key}"].append(value)
                student_losses = update(agents[STUDENT_GROUP], buffers[STUDENT_GROUP],
                                        config.td3.gradient_steps, buffers["trace"])
                for key, value in student_losses.items():
                    losses[f"student_{key}"].append(value)
                gradient_steps += config.td3.gradient_steps * 2
        finished = int(batch["next", "done"].sum())
        episodes += finished
        bar.update(finished)
        if warming_up and episodes >= config.collector.warmup_episodes:
            warming_up = False
            policy.policies = make_policies(config, agents, explore=True)
        stop = episodes >= config.episodes or (config.env_steps is not None and env_steps >= config.env_steps)
        if episodes >= next_eval or stop:
            next_eval = (episodes // config.eval.every_episodes + 1) * config.eval.every_episodes
            results = evaluate(agents, eval_sets, config, device)
            train_result, track = results["train"], results.get("racetrack")
            last_success = train_result.success_rate
            row = {
                "episode": episodes, "env_steps": env_steps, "teacher_env_steps": teacher_steps,
                "student_env_steps": student_steps, "gradient_steps": gradient_steps,
                "wall_time": round(time.perf_counter() - started, 3),
                "success_rate": train_result.success_rate,
                "racetrack_success_rate": track.success_rate if track else None,
                "final_distance": train_result.final_distance,
                "racetrack_final_distance": track.final_distance if track else None,
                "steps_to_goal": None if math.isnan(train_result.steps_to_goal) else train_result.steps_to_goal,
                "student_reward_last100": _mean(student_rewards),
                "teacher_reward_last100": _mean(v for q in teacher_rewards for v in q),
                "goal_distance": _mean(goal_distances),
                "loss_student_actor": _mean(losses["student_loss_actor"]),
                "loss_student_critic": _mean(losses["student_loss_qvalue"]),
                "loss_bc": _mean(losses["student_loss_bc"]),
                "loss_teacher_actor": _mean(losses["teacher_loss_actor"]),
                "loss_teacher_critic": _mean(losses["teacher_loss_qvalue"]),
            }
            for k in range(n_teachers):
                row[f"teacher_{k}_reward_last100"] = _mean(teacher_rewards[k])
            run.metrics.append(row)
            losses.clear()
            if tb is not None:
                for key, value in row.items():
                    if key != "episode" and value is not None:
                        tb.log_scalar(key, float(value), step=episodes)
        if episodes >= next_checkpoint or stop:
            next_checkpoint = (episodes // config.log.checkpoint_every_episodes + 1) * config.log.checkpoint_every_episodes
            save_checkpoint(run, episodes, agents)
        bar.set_postfix(success=f"{last_success:.2f}",
                        steps_per_s=f"{env_steps / (time.perf_counter() - started):.0f}")
        if stop:
            break
    bar.close()
    collector.shutdown()
    env.close()
    return run.path


def save_checkpoint(run: RunDir, episode: int, agents: dict[str, TD3Agent]) -> Path:
    """The networks, targets and optimisers of every agent, written atomically."""
    path = run.checkpoint_path(episode)
    atomic_torch_save({"episode": episode, "config": config_to_dict(run.config),
                       "agents": {group: agent.state_dict() for group, agent in agents.items()}}, path)
    return path


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)
    try:
        config = load_config(args.config, overrides=args.overrides)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = args.out or f"runs/{Path(args.config or 'default').stem}-seed{config.seed}"
    try:
        path = train(config, out)
    except FileExistsError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    logger.info("run written to %s", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
