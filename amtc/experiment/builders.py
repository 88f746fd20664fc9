"""The pieces of a run, built from its config: env, agents, collection policies, buffers, goal sets.

``train`` and ``evaluate`` and the benchmarks build through these, so a piece is made the same
way wherever it is used.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import torch

from amtc.envs.layouts import RandomLayout
from amtc.envs.rules import has_teachers, teachers_learn
from amtc.envs.worlds import WorldSpec, world_spec
from amtc.experiment.evaluation import EvalEnvPool, EvalResult, evaluate_student, make_eval_cases
from amtc.learning.hindsight import HindsightRelabeller
from amtc.learning.n_step import NStep
from amtc.learning.networks import PRESETS, NetworkSpec
from amtc.learning.replay import make_buffer, packed_size
from amtc.learning.td3 import TD3Agent, TD3Hyperparameters, make_agent
from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.policy import UniformPolicy
from amtc.rollout.rows import STUDENT_GROUP, teacher_group, view_shapes
from amtc.runs.sections import Config, ConfigError, NetworkSection


def run_world(config: Config) -> WorldSpec:
    """The spec of the world the run plays in (``game.world``, ``game.maze``)."""
    return world_spec(config.game.world, config.game.maze)


def game_kwargs(config: Config) -> dict:
    game = config.game
    if game.world == "car":
        layout = RandomLayout(n_boxes=game.n_boxes, gap=game.box_gap) if game.layout == "random" else game.layout
        where = dict(layout=layout)
    else:
        where = dict(world=game.world, maze=game.maze)
    kwargs = dict(
        n_teachers=game.n_teachers, goals_per_teacher=game.goals_per_teacher,
        teacher_steps=game.teacher_steps, student_steps=game.student_steps,
        success_radius=game.success_radius, **where,
        student_success_reward=game.student_success_reward,
        student_failure_reward=game.student_failure_reward,
        teacher_success_reward=game.teacher_success_reward,
        teacher_failure_reward=game.teacher_failure_reward,
        maps=reads_maps(config),
    )
    if game.goal_offset is not None:
        kwargs["goal_offset"] = tuple(game.goal_offset)
    if game.goal_distance is not None:
        kwargs["goal_distance"] = tuple(game.goal_distance)
    if game.start_noise:
        kwargs["start_noise"] = game.start_noise
    return kwargs


def make_env(config: Config) -> TeacherStudentBatchEnv:
    return TeacherStudentBatchEnv(
        config.collector.num_envs, curriculum=config.game.curriculum, seed=config.seed,
        processes=config.collector.processes, **game_kwargs(config),
    )


def make_network(config: Config) -> NetworkSpec:
    """The run's layer sizes: its ``network.preset``, each ``network`` key that is set replacing
    the part of the same name."""
    section = config.network
    overrides = {name: getattr(section, name) for name in NetworkSection.OVERRIDES
                 if getattr(section, name) is not None}
    return dataclasses.replace(PRESETS[section.preset], **overrides)


def make_agents(config: Config, device: torch.device) -> dict[str, TD3Agent]:
    """One TD3 agent per learning group: ``teacher_{k}`` (unless teachers do not learn) and ``student``."""
    td3 = config.td3
    hyper = TD3Hyperparameters(
        gamma=td3.gamma, tau=td3.tau, policy_noise=td3.policy_noise, noise_clip=td3.noise_clip,
        policy_delay=td3.policy_delay, actor_lr=td3.lr, critic_lr=td3.lr,
        exploration_sigma=td3.exploration_sigma, exploration_correlation=td3.exploration_correlation,
    )
    network = make_network(config)
    teacher_hyper = student_hyper = hyper
    if td3.clip_targets:
        ranges = config.target_ranges()
        teacher_hyper = dataclasses.replace(hyper, target_range=ranges["teacher"])
        student_hyper = dataclasses.replace(hyper, target_range=ranges["student"])
    if td3.student_n_step > 1:
        student_hyper = dataclasses.replace(student_hyper, n_step=True)
    agents: dict[str, TD3Agent] = {}
    world = run_world(config)
    shapes = view_shapes(world)
    if teachers_learn(config.game.curriculum):
        for k in range(config.game.n_teachers):
            state_dim, channels = shapes["teacher"]
            agents[teacher_group(k)] = make_agent(
                state_dim=state_dim, map_channels=channels, network=network, hyperparameters=teacher_hyper,
                device=device, world=world,
            )
    use_bc = config.bc.weight > 0 and has_teachers(config.game.curriculum)
    teacher_actors = [agents[teacher_group(k)].actor for k in range(config.game.n_teachers)] \
        if teachers_learn(config.game.curriculum) else []
    state_dim, channels = shapes["student"]
    agents[STUDENT_GROUP] = make_agent(
        state_dim=state_dim, map_channels=channels, network=network, hyperparameters=student_hyper,
        bc_target=config.bc.target if use_bc else None, bc_weight=config.bc.weight,
        teacher_actors=teacher_actors, device=device, world=world,
    )
    return agents


def make_policies(config: Config, agents: dict[str, TD3Agent], explore: bool) -> dict:
    """The collection policy of every group: uniform random during warm-up and for random teachers."""
    world = run_world(config)
    uniform = UniformPolicy(world.action_low, world.action_high)
    policies = {}
    for k in range(config.game.n_teachers):
        group = teacher_group(k)
        policies[group] = agents[group].collection_policy if explore and group in agents else uniform
    policies[STUDENT_GROUP] = agents[STUDENT_GROUP].collection_policy if explore else uniform
    return policies


def make_buffers(config: Config) -> dict:
    """A replay buffer per learning group, and the teachers' traces unless there are none; maps,
    when the networks read them, kept 8 pixels to a byte."""
    groups = [STUDENT_GROUP]
    if teachers_learn(config.game.curriculum):
        groups += [teacher_group(k) for k in range(config.game.n_teachers)]
    if has_teachers(config.game.curriculum):
        groups.append("trace")
    packed = reads_maps(config)
    return {group: make_buffer(config.td3.buffer_size, config.td3.batch_size, packed_maps=packed) for group in groups}


def reads_maps(config: Config) -> bool:
    """Whether the run's networks read the map; the replay buffers keep maps only if they do."""
    return make_network(config).map_view != "none"


def replay_bytes(config: Config, groups) -> int:
    """Memory the replay buffers take once allocated (each at its full ``td3.buffer_size``; maps
    packed 8 pixels to a byte, or one zero a channel when the networks read none)."""
    maps = reads_maps(config)

    def stored_shape(name: str, shape: tuple) -> tuple:
        if name != "occupancy":
            return shape
        return (shape[0], packed_size(*shape[1:])) if maps else shape[:1]

    def size(space) -> int:
        return sum(int(np.prod(stored_shape(name, part.shape))) * part.dtype.itemsize
                   for name, part in space.spaces.items())

    world = run_world(config)
    student_space, teacher_space = world.student_space(), world.teacher_space()
    action, step = 2 * 4, 4 + 3  # float32 action; float32 reward and three bool flags
    per_group = {"trace": size(student_space) + action}
    total = 0
    for group in groups:
        if group in per_group:
            total += per_group[group]
        elif group == STUDENT_GROUP:
            total += 2 * size(student_space) + action + step + 8  # + int64 teacher index
        else:
            total += 2 * size(teacher_space) + action + step
    return total * config.td3.buffer_size


def check_replay_memory(config: Config, groups) -> None:
    """Refuse replay buffers that cannot fit in this machine's memory, before anything is written."""
    needed = replay_bytes(config, groups)
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return
    if needed > physical:
        raise ConfigError(
            f"td3.buffer_size={config.td3.buffer_size} needs about {needed / 1e9:.1f} GB for "
            f"{len(groups)} replay buffers, more than this machine's {physical / 1e9:.1f} GB of memory"
        )


def make_relabeller(config: Config) -> HindsightRelabeller | None:
    """The student's hindsight relabelling, or None when nothing is relabelled (``her.goals`` 0,
    ``her.traces`` false)."""
    if config.her.goals == 0 and not config.her.traces:
        return None
    game = config.game
    return HindsightRelabeller(config.her.goals, game.success_radius, game.student_success_reward,
                               game.student_failure_reward, map_raster=run_world(config).raster())


def make_n_step(config: Config) -> NStep | None:
    """The student's n-step transitions (``td3.student_n_step`` > 1), or None for TD(0)."""
    if config.td3.student_n_step == 1:
        return None
    game = config.game
    return NStep(config.td3.student_n_step, config.td3.gamma, game.success_radius, game.student_success_reward,
                 game.student_failure_reward)


EVAL_SET_TITLES = {"train": "held-out", "racetrack": "racetrack", "test": "test",
                   "test_racetrack": "test racetrack", "hard": "harder"}
"""What logs, tables and GIFs call each set of ``make_eval_sets`` (metrics columns keep the keys:
``success_rate`` for the held-out set, ``<set>_success_rate`` for the others)."""


def make_eval_sets(config: Config, test: bool = False) -> dict:
    """The held-out sets (``train``, ``racetrack``) and, with ``test``, the test sets (``test``,
    ``test_racetrack``: drawn the same way from ``eval.test_seed``), as a run evaluates them.
    A set of 0 goals is left out. Each set has a seed of its own, so adding one changes no other."""
    if config.eval.train_goals < 1:
        raise ConfigError(f"eval.train_goals must be at least 1 (every metrics row reports the held-out "
                          f"goals of the training layout), got {config.eval.train_goals}")
    drawn = [("train", config.game.layout, config.eval.train_goals, config.eval.seed),
             ("racetrack", "racetrack", config.eval.racetrack_goals, config.eval.seed + 1)]
    if test:
        drawn += [("test", config.game.layout, config.eval.test_goals, config.eval.test_seed),
                  ("test_racetrack", "racetrack", config.eval.test_racetrack_goals, config.eval.test_seed + 1)]
    common = dict(n_boxes=config.game.n_boxes, box_gap=config.game.box_gap,
                  success_radius=config.game.success_radius, max_distance=config.eval.max_goal_distance,
                  world=config.game.world, maze=config.game.maze)
    return {name: make_eval_cases(layout, n, seed, **common) for name, layout, n, seed in drawn if n}


def make_hard_set(config: Config) -> dict:
    """The harder set a run is evaluated on once, when it ends (``eval.hard_goals``; none when 0):
    drawn like the held-out goals of the training layout, from ``eval.hard_seed``, but
    ``eval.hard_min_distance`` to ``eval.hard_max_distance`` from the start, so that a ceiling on
    the held-out goals cannot hide a difference between runs."""
    eval_config = config.eval
    if not eval_config.hard_goals:
        return {}
    return {"hard": make_eval_cases(config.game.layout, eval_config.hard_goals, eval_config.hard_seed,
                                    n_boxes=config.game.n_boxes, box_gap=config.game.box_gap,
                                    success_radius=config.game.success_radius,
                                    min_distance=eval_config.hard_min_distance,
                                    max_distance=eval_config.hard_max_distance,
                                    world=config.game.world, maze=config.game.maze)}


def evaluate(actor, eval_sets: dict, config: Config, device, max_steps: int | None = None,
             pool: EvalEnvPool | None = None, contacts: bool = False) -> dict[str, EvalResult]:
    """The student ``actor`` (no exploration noise) on each set, as the run configures;
    ``max_steps`` replaces ``eval.max_steps``; ``pool`` (:func:`make_eval_pool`) lends the envs;
    ``contacts`` notes each attempt's collisions too."""
    return {
        name: evaluate_student(actor, cases, max_steps=config.eval.max_steps if max_steps is None else max_steps,
                               success_radius=config.game.success_radius,
                               num_envs=config.collector.num_envs, device=device, pool=pool, contacts=contacts,
                               world=config.game.world, maze=config.game.maze)
        for name, cases in eval_sets.items()
    }


def make_eval_pool(config: Config) -> EvalEnvPool:
    """The envs a run's evaluations share (``close`` it when the run ends); they draw maps only if the
    run's networks read them."""
    return EvalEnvPool(config.collector.num_envs, config.eval.max_steps, config.game.success_radius,
                       maps=reads_maps(config), world=config.game.world, maze=config.game.maze)
