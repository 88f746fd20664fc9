"""Stable-Baselines3's TD3 + HER on an amtc run's held-out goals: the baseline of
:mod:`benchmarks.learning.learning_speed`, which runs it in a process of its own.

- Learner: SB3 ``TD3`` with ``HerReplayBuffer`` (``future`` strategy, 4 relabelled goals), batch
  256, one gradient step per env step, Gaussian exploration noise of 0.1 (on SB3's [-1, 1] action
  scale); everything else is SB3's default (learning rate 1e-3, gamma 0.99, [400, 300] networks,
  100 random steps first). The buffer holds every transition of a run of this length.
- Env: ``GoalReachingEnv(observation_format="goal_dict")``: the 7 car values, the achieved and the
  desired goal; attempts of the run's ``eval.max_steps`` steps with its ``game.success_radius``.
- Goals: each attempt's start and goal are drawn like the run's held-out goals
  (:func:`amtc.experiment.evaluation.make_eval_cases` with the arguments of
  :func:`amtc.experiment.builders.make_eval_sets`: the training layout, 2 m to
  ``eval.max_goal_distance``, reachable), each from a seed of this learner's own generator that is
  never a held-out seed.
- Evaluation: the actor, deterministic, through :func:`amtc.experiment.builders.evaluate`
  (:func:`~amtc.experiment.evaluation.evaluate_student` on exactly the run's held-out sets, as
  training evaluates) every ``eval_every_steps`` env steps or ``eval_every_seconds`` of wall time,
  whichever comes first, and once more when the time is up. Its time counts as wall time, as it
  does for amtc. One CSV row an evaluation, written as it happens.

``python -m benchmarks.learning.sb3_her --minutes M --seed S --csv PATH [--amtc-config PRESET] [key=value ...]``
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
from amtc.experiment.config import Config, load_config
from amtc.experiment.evaluation import EvalCase, make_eval_cases

logger = logging.getLogger(__name__)

N_SAMPLED_GOAL = 4
BATCH_SIZE = 256
ACTION_NOISE_SIGMA = 0.1
LEARNING_STARTS = 100
BUFFER_SIZE = 300_000
"""More transitions than a 20-minute run takes, so no attempt is ever overwritten."""
START_CLEARANCE = 0.5
"""The clearance evaluation gives a case's start (the world's smallest spawn margin)."""

COLUMNS = ("env_steps", "episodes", "gradient_steps", "wall_time", "success_rate",
           "racetrack_success_rate", "final_distance", "racetrack_final_distance", "steps_to_goal")


def held_out_seeds(config: Config) -> set[int]:
    """The seeds the run's held-out sets are drawn from (:func:`make_eval_sets`)."""
    return {config.eval.seed, config.eval.seed + 1}


def training_case(config: Config, seed: int) -> EvalCase:
    """One start and goal drawn exactly as a held-out case of ``config`` is, from ``seed``."""
    if seed in held_out_seeds(config):
        raise ValueError(f"seed {seed} is a held-out seed of the run")
    return make_eval_cases(config.game.layout, 1, seed, n_boxes=config.game.n_boxes,
                           box_gap=config.game.box_gap, success_radius=config.game.success_radius,
                           max_distance=config.eval.max_goal_distance)[0]


class HeldOutLikeGoals(gym.Wrapper):
    """Resets each attempt to a :func:`training_case` whose seed comes from ``rng``."""

    def __init__(self, env: GoalReachingEnv, config: Config, rng: np.random.Generator):
        super().__init__(env)
        self.config, self.rng = config, rng

    def reset(self, *, seed=None, options=None):
        excluded = held_out_seeds(self.config)
        case_seed = int(self.rng.integers(2**62))
        while case_seed in excluded:
            case_seed = int(self.rng.integers(2**62))
        case = training_case(self.config, case_seed)
        return self.env.reset(seed=seed, options={"layout": case.layout, "pose": case.start, "goal": case.goal})


def make_training_env(config: Config, seed: int) -> gym.Env:
    env = GoalReachingEnv(layout="empty", max_steps=config.eval.max_steps,
                          success_radius=config.game.success_radius, spawn_margin=START_CLEARANCE,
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


def make_model(env: gym.Env, seed: int):
    from stable_baselines3 import TD3, HerReplayBuffer
    from stable_baselines3.common.noise import NormalActionNoise

    return TD3("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
               replay_buffer_kwargs=dict(n_sampled_goal=N_SAMPLED_GOAL, goal_selection_strategy="future"),
               batch_size=BATCH_SIZE, train_freq=1, gradient_steps=1, learning_starts=LEARNING_STARTS,
               buffer_size=BUFFER_SIZE, action_noise=NormalActionNoise(np.zeros(2), np.full(2, ACTION_NOISE_SIGMA)),
               seed=seed, device="cpu", verbose=0)


def run(config: Config, seconds: float, csv_path: str | Path, *, seed: int,
        eval_every_steps: int = 5000, eval_every_seconds: float = 60.0) -> list[dict]:
    """Train for ``seconds`` of wall time, evaluating as the module says; returns the rows written."""
    from stable_baselines3.common.callbacks import BaseCallback

    if not seconds > 0:
        raise ValueError(f"seconds must be positive, got {seconds!r}")
    if not (isinstance(eval_every_steps, int) and eval_every_steps > 0) or not eval_every_seconds > 0:
        raise ValueError("eval_every_steps and eval_every_seconds must be positive")
    eval_sets = make_eval_sets(config)
    model = make_model(make_training_env(config, seed), seed)
    student = SB3Student(model)
    rows: list[dict] = []
    with open(csv_path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        handle.flush()

        def evaluation_row(wall_time: float) -> dict:
            results = evaluate(student, eval_sets, config, "cpu")
            train, track = results["train"], results.get("racetrack")
            row = {"env_steps": model.num_timesteps, "episodes": model._episode_num,
                   "gradient_steps": model._n_updates, "wall_time": round(wall_time, 3),
                   "success_rate": train.success_rate,
                   "racetrack_success_rate": track.success_rate if track else None,
                   "final_distance": train.final_distance,
                   "racetrack_final_distance": track.final_distance if track else None,
                   "steps_to_goal": None if np.isnan(train.steps_to_goal) else train.steps_to_goal}
            rows.append(row)
            writer.writerow(row)
            handle.flush()
            logger.info("sb3: %d env steps, %.0f s: held-out success %.2f", row["env_steps"], wall_time,
                        row["success_rate"])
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
    parser.add_argument("--amtc-config", default=None, help="the amtc preset whose held-out goals are used")
    parser.add_argument("--eval-every-steps", type=int, default=5000)
    parser.add_argument("--eval-every-seconds", type=float, default=60.0)
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="amtc config overrides")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logger.setLevel(logging.INFO)
    torch.set_num_threads(1)
    config = load_config(args.amtc_config, args.overrides)
    run(config, args.minutes * 60, args.csv, seed=args.seed, eval_every_steps=args.eval_every_steps,
        eval_every_seconds=args.eval_every_seconds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
