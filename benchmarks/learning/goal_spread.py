"""Where untrained teachers set goals: i.i.d. Gaussian against Ornstein-Uhlenbeck exploration.

The default preset's game and agents, collected exactly as in training (``make_env``,
``make_policies``, the collector and :class:`amtc.learning.trials.TrialAssembler`), before any update: for
each exploration setting it prints, over ``--trials`` trials with ``--steps`` teacher steps, the
goal's distance from the start and its bearing from the start heading (0 degrees: straight
ahead). The goals teachers set are what the student trains on and, with ``bc.target=trace``,
what it clones: a narrow cone of bearings teaches it to drive straight.

Run: ``python -m benchmarks.learning.goal_spread [--trials 200] [--steps 60]``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

from amtc.experiment.builders import make_agents, make_env, make_policies
from amtc.experiment.train import TURNS_PER_BATCH
from amtc.learning.trials import TrialAssembler
from amtc.rollout.collector import make_collector
from amtc.rollout.policy import CurriculumPolicy
from amtc.runs.config import load_config

SETTINGS = {
    "i.i.d. Gaussian, std 0.1 (paper)": ["td3.exploration_sigma=0.1", "td3.exploration_correlation=0"],
    "i.i.d. Gaussian, std 0.5": ["td3.exploration_sigma=0.5", "td3.exploration_correlation=0"],
    "Ornstein-Uhlenbeck, rho 0.9, std 0.5 (default)": ["td3.exploration_sigma=0.5",
                                                       "td3.exploration_correlation=0.9"],
}


def spread(overrides: list[str], trials: int, steps: int, seed: int = 0, num_envs: int = 25) -> dict[str, float]:
    """Goal distance (m) and absolute bearing (degrees) statistics over ``trials`` trials."""
    config = load_config(None, [*overrides, f"game.teacher_steps={steps}",
                                f"collector.num_envs={num_envs}", f"seed={seed}"])
    torch.manual_seed(config.seed)
    agents = make_agents(config, torch.device("cpu"))
    env = make_env(config)
    policy = CurriculumPolicy(make_policies(config, agents, explore=True), config.game.n_teachers)
    collector = make_collector(env, policy, frames_per_batch=num_envs * TURNS_PER_BATCH)
    assembler = TrialAssembler(num_envs)
    distances, bearings = [], []
    with torch.no_grad():
        for batch in collector:
            for trial in assembler.add(batch):
                x, y, _, _, yaw, _, _, gx, gy = trial.student[0]["state"].tolist()
                yaw *= math.pi
                dx, dy = gx - x, gy - y
                forward = math.cos(yaw) * dx + math.sin(yaw) * dy
                left = math.cos(yaw) * dy - math.sin(yaw) * dx
                distances.append(math.hypot(dx, dy))
                bearings.append(abs(math.degrees(math.atan2(left, forward))))
            if len(distances) >= trials:
                break
    collector.shutdown()
    env.close()
    distances, bearings = np.array(distances[:trials]), np.array(bearings[:trials])
    return {"distance": float(distances.mean()), "bearing_median": float(np.median(bearings)),
            "bearing_p90": float(np.percentile(bearings, 90)),
            "beyond_45": float((bearings > 45).mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--steps", type=int, default=60, help="teacher steps a trial (default preset: 60)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"| exploration ({args.trials} trials of {args.steps} steps) | goal distance (m) | "
          "median bearing (deg) | 90th percentile bearing (deg) | share beyond 45 deg |")
    print("|---|---|---|---|---|")
    for name, overrides in SETTINGS.items():
        r = spread(overrides, args.trials, args.steps)
        print(f"| {name} | {r['distance']:.2f} | {r['bearing_median']:.0f} | {r['bearing_p90']:.0f} | "
              f"{r['beyond_45']:.2f} |")


if __name__ == "__main__":
    main()
