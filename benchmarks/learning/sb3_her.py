"""One SB3 peer (TD3 or SAC with HER, :mod:`benchmarks.learning.peer_configs`) on an amtc run's goals:
the learner that :mod:`benchmarks.learning.learning_speed` and :mod:`benchmarks.learning.peer_tuning`
run, each in a process of its own.

- Learner: the named :class:`~benchmarks.learning.peer_configs.PeerConfig`, one gradient step per
  env step; everything it does not name is SB3's default. The buffer holds every transition of an
  hour's run.
- Env: ``GoalReachingEnv(observation_format="goal_dict")``: the 7 car values, the achieved and the
  desired goal; attempts of the run's ``eval.max_steps`` steps with its ``game.success_radius``; the
  peer's reward convention (0 / -1 unless it says otherwise).
- Goals: each attempt's start and goal are drawn like the run's held-out goals
  (:func:`amtc.experiment.evaluation.make_eval_cases` with the arguments of
  :func:`amtc.experiment.builders.make_eval_sets`: the training layout, 2 m to
  ``eval.max_goal_distance``, reachable), each from a seed of this learner's own generator that is
  never the seed of an evaluation set (held-out, test or tuning).
- Evaluation: the actor, deterministic, through :func:`amtc.experiment.builders.evaluate` every
  ``eval_every_steps`` env steps or ``eval_every_seconds`` of wall time, whichever comes first, and
  once more when the time is up; its time counts as wall time, as it does for amtc. Either on
  exactly the run's held-out and test sets (``held-out``, as training evaluates), or on the tuning
  sets alone (``tuning``: drawn like the test sets from :data:`TUNING_SEED`), so that tuning never
  sees a goal that a comparison is scored on. One CSV row an evaluation, written as it happens,
  with amtc's ``metrics.csv`` column names (``success_rate`` for the held-out goals,
  ``test_success_rate``, ``tuning_success_rate``, ...).

``python -m benchmarks.learning.sb3_her --minutes M --seed S --csv PATH [--peer NAME]
[--evaluate held-out|tuning] [--amtc-config PRESET] [key=value ...]``
"""

from __future__ import annotations

import argparse
import csv
import logging
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDictBase

from amtc.envs.goal_reaching import GOAL_DICT, GoalReachingEnv
from amtc.experiment.builders import evaluate, make_eval_sets
from amtc.experiment.evaluation import EvalCase, make_eval_cases
from amtc.runs.config import config_from_dict, config_to_dict, load_config
from amtc.runs.sections import Config, ConfigError
from benchmarks.learning.peer_configs import BEST, PeerConfig, peer

logger = logging.getLogger(__name__)

BUFFER_SIZE = 1_000_000
"""RL Zoo's size, more transitions than an hour's run takes, so no attempt is ever overwritten."""
START_CLEARANCE = 0.5
"""The clearance evaluation gives a case's start (the world's smallest spawn margin)."""
TUNING_SEED = 24680
"""The tuning sets are drawn like the test sets, from this seed (goals) and the next (racetrack)."""
EVALUATIONS = ("held-out", "tuning")
STEP_COLUMNS = ("env_steps", "episodes", "gradient_steps", "wall_time")


def reserved_seeds(config: Config) -> set[int]:
    """The seeds of every evaluation set: held-out, test and tuning, each with its racetrack's."""
    return {seed + offset for seed in (config.eval.seed, config.eval.test_seed, TUNING_SEED) for offset in (0, 1)}


def evaluation_sets(config: Config, which: str) -> dict[str, list[EvalCase]]:
    """The sets a run is scored on: ``held-out`` (the held-out and test sets, as training evaluates
    them) or ``tuning`` (sets drawn like the test ones from :data:`TUNING_SEED`)."""
    if which == "held-out":
        return make_eval_sets(config, test=True)
    if which != "tuning":
        raise ValueError(f"the evaluation must be one of {EVALUATIONS}, got {which!r}")
    if not config.eval.test_goals:
        raise ConfigError("the tuning sets are drawn like the test sets: eval.test_goals must be at least 1")
    data = config_to_dict(config)
    data["eval"]["test_seed"] = TUNING_SEED
    sets = make_eval_sets(config_from_dict(data), test=True)
    return {name.replace("test", "tuning"): sets[name] for name in ("test", "test_racetrack") if name in sets}


def column(set_name: str, metric: str) -> str:
    """A set's column, as amtc's ``metrics.csv`` names it: ``success_rate`` for the held-out goals
    (``train``), ``racetrack_success_rate``, ``test_success_rate``, ``tuning_success_rate``, ..."""
    return metric if set_name == "train" else f"{set_name}_{metric}"


def columns(set_names) -> list[str]:
    names = list(set_names)
    metrics = [column(name, metric) for name in names for metric in ("success_rate", "final_distance")]
    return [*STEP_COLUMNS, *metrics, column(names[0], "steps_to_goal")]


def training_case(config: Config, seed: int) -> EvalCase:
    """One start and goal drawn exactly as a held-out case of ``config`` is, from ``seed``."""
    if seed in reserved_seeds(config):
        raise ValueError(f"seed {seed} is the seed of an evaluation set")
    return make_eval_cases(config.game.layout, 1, seed, n_boxes=config.game.n_boxes,
                           box_gap=config.game.box_gap, success_radius=config.game.success_radius,
                           max_distance=config.eval.max_goal_distance)[0]


class HeldOutLikeGoals(gym.Wrapper):
    """Resets each attempt to a :func:`training_case` whose seed comes from ``rng``."""

    def __init__(self, env: GoalReachingEnv, config: Config, rng: np.random.Generator):
        super().__init__(env)
        self.config, self.rng = config, rng

    def reset(self, *, seed=None, options=None):
        excluded = reserved_seeds(self.config)
        case_seed = int(self.rng.integers(2**62))
        while case_seed in excluded:
            case_seed = int(self.rng.integers(2**62))
        case = training_case(self.config, case_seed)
        return self.env.reset(seed=seed, options={"layout": case.layout, "pose": case.start, "goal": case.goal})


def make_training_env(config: Config, seed: int, learner: PeerConfig) -> gym.Env:
    env = GoalReachingEnv(layout="empty", max_steps=config.eval.max_steps,
                          success_radius=config.game.success_radius, spawn_margin=START_CLEARANCE,
                          success_reward=learner.success_reward, failure_reward=learner.failure_reward,
                          observation_format=GOAL_DICT)
    return HeldOutLikeGoals(env, config, np.random.default_rng([seed, 1]))


class SB3Student:
    """An SB3 model as an evaluation policy: ``state`` (B, 9) = 7 car values + goal -> ``action``."""

    def __init__(self, model):
        self.model = model

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = tensordict["state"].cpu().numpy()
        observation = {"observation": state[:, :7],
                       "achieved_goal": state[:, :2].astype(np.float64),
                       "desired_goal": state[:, 7:9].astype(np.float64)}
        action, _ = self.model.predict(observation, deterministic=True)
        return tensordict.set("action", torch.as_tensor(action, dtype=torch.float32, device=tensordict.device))


def make_model(env: gym.Env, learner: PeerConfig, seed: int):
    """The SB3 model ``learner`` names, on ``env``, with one gradient step per env step."""
    from stable_baselines3 import SAC, TD3, HerReplayBuffer
    from stable_baselines3.common.noise import NormalActionNoise

    common = dict(replay_buffer_class=HerReplayBuffer,
                  replay_buffer_kwargs=dict(n_sampled_goal=learner.n_sampled_goal, goal_selection_strategy="future"),
                  learning_rate=learner.learning_rate, batch_size=learner.batch_size, gamma=learner.gamma,
                  learning_starts=learner.learning_starts, buffer_size=BUFFER_SIZE, train_freq=1, gradient_steps=1,
                  policy_kwargs=dict(net_arch=list(learner.net_arch)), seed=seed, device="cpu", verbose=0)
    if learner.algorithm == "td3":
        noise = NormalActionNoise(np.zeros(2), np.full(2, learner.action_noise))
        return TD3("MultiInputPolicy", env, action_noise=noise, **common)
    return SAC("MultiInputPolicy", env, ent_coef=learner.ent_coef, **common)


def run(config: Config, seconds: float, csv_path: str | Path, *, seed: int, learner: PeerConfig,
        evaluation: str = "held-out", eval_every_steps: int = 5000, eval_every_seconds: float = 60.0) -> list[dict]:
    """Train for ``seconds`` of wall time, evaluating as the module says; returns the rows written."""
    from stable_baselines3.common.callbacks import BaseCallback

    if not seconds > 0:
        raise ValueError(f"seconds must be positive, got {seconds!r}")
    if not (isinstance(eval_every_steps, int) and eval_every_steps > 0) or not eval_every_seconds > 0:
        raise ValueError("eval_every_steps and eval_every_seconds must be positive")
    eval_sets = evaluation_sets(config, evaluation)
    model = make_model(make_training_env(config, seed, learner), learner, seed)
    student = SB3Student(model)
    rows: list[dict] = []
    with open(csv_path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns(eval_sets))
        writer.writeheader()
        handle.flush()

        def evaluation_row(wall_time: float) -> dict:
            results = evaluate(student, eval_sets, config, "cpu")
            row = {"env_steps": model.num_timesteps, "episodes": model._episode_num,
                   "gradient_steps": model._n_updates, "wall_time": round(wall_time, 3)}
            for name, result in results.items():
                row[column(name, "success_rate")] = result.success_rate
                row[column(name, "final_distance")] = result.final_distance
            first = results[next(iter(eval_sets))]
            row[column(next(iter(eval_sets)), "steps_to_goal")] = (
                None if np.isnan(first.steps_to_goal) else first.steps_to_goal)
            rows.append(row)
            writer.writerow(row)
            handle.flush()
            logger.info("sb3: %d env steps, %.0f s: %s", row["env_steps"], wall_time,
                        ", ".join(f"{name} {result.success_rate:.2f}" for name, result in results.items()))
            return row

        class Evaluations(BaseCallback):
            def _on_training_start(self) -> None:
                self.last_steps, self.last_time = 0, 0.0

            def _on_step(self) -> bool:
                now = time.perf_counter() - started
                if now >= seconds:
                    return False
                due = self.num_timesteps - self.last_steps >= eval_every_steps
                if due or now - self.last_time >= eval_every_seconds:
                    evaluation_row(now)
                    self.last_steps, self.last_time = self.num_timesteps, now
                return True

        try:
            started = time.perf_counter()
            model.learn(total_timesteps=10**9, callback=Evaluations())
            if not rows or rows[-1]["env_steps"] != model.num_timesteps:
                evaluation_row(time.perf_counter() - started)
        finally:
            model.get_env().close()
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.learning.sb3_her", description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, required=True, help="wall time to train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--csv", required=True, help="where the evaluation rows go")
    parser.add_argument("--peer", default=BEST["td3"], help=f"a peer configuration's name (default {BEST['td3']})")
    parser.add_argument("--evaluate", choices=EVALUATIONS, default="held-out",
                        help="score on the held-out and test sets, or on the tuning sets alone")
    parser.add_argument("--amtc-config", default=None, help="the amtc preset whose goals are used")
    parser.add_argument("--eval-every-steps", type=int, default=5000)
    parser.add_argument("--eval-every-seconds", type=float, default=60.0)
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="amtc config overrides")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logger.setLevel(logging.INFO)
    torch.set_num_threads(1)
    try:
        learner = peer(args.peer)
        config = load_config(args.amtc_config, args.overrides)
    except (ValueError, FileNotFoundError) as error:
        parser.exit(2, f"error: {error}\n")
    run(config, args.minutes * 60, args.csv, seed=args.seed, learner=learner, evaluation=args.evaluate,
        eval_every_steps=args.eval_every_steps, eval_every_seconds=args.eval_every_seconds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
