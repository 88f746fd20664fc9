"""Where untrained teachers set goals: i.i.d. Gaussian against Ornstein-Uhlenbeck exploration.

A fresh teacher (the default preset's network) drives ``--trials`` trials of ``--steps`` steps
from random starts in the empty arena with its exploration policy, exactly as in collection
(the policy's noise memory handed back each turn, restarted on the first). For each setting it
prints the goal's distance from the start and its bearing from the start heading (0 degrees:
straight ahead). Goals the teacher sets are what the student trains on and, with
``bc.target=trace``, what it clones: a narrow cone of bearings teaches it to drive straight.

Run: ``python -m benchmarks.goal_spread [--trials 200] [--steps 60]``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch
from tensordict import TensorDict

from amtc.agents import TD3Hyperparameters, make_agent
from amtc.config import load_config
from amtc.observations import teacher_observation
from amtc.train import make_network
from amtc.world import CarWorld

SETTINGS = {
    "i.i.d. Gaussian, std 0.1 (paper)": dict(exploration_sigma=0.1, exploration_correlation=0.0),
    "i.i.d. Gaussian, std 0.5": dict(exploration_sigma=0.5, exploration_correlation=0.0),
    "Ornstein-Uhlenbeck, rho 0.9, std 0.5 (default)": dict(exploration_sigma=0.5, exploration_correlation=0.9),
}


def spread(noise: dict, trials: int, steps: int, seed: int = 0, batch: int = 25) -> dict[str, float]:
    """Goal distance (m) and absolute bearing (degrees) statistics over ``trials`` trials."""
    torch.manual_seed(seed)
    network = make_network(load_config(None))
    agent = make_agent(state_dim=7, map_channels=2, network=network,
                       hyperparameters=TD3Hyperparameters(**noise))
    rng = np.random.default_rng(seed)
    worlds = [CarWorld(layout="empty") for _ in range(batch)]
    distances, bearings = [], []
    try:
        for _ in range(math.ceil(trials / batch)):
            starts = []
            for world in worlds:
                world.reset(seed=int(rng.integers(2**31)))
                x, y, yaw = world.state()[[0, 1, 4]]
                starts.append((x, y, yaw * math.pi))
            memory = TensorDict({}, batch_size=[batch])
            for step in range(steps):
                observations = [teacher_observation(world) for world in worlds]
                td = TensorDict({
                    "state": torch.from_numpy(np.stack([o["state"] for o in observations])),
                    "occupancy": torch.from_numpy(np.stack([o["occupancy"] for o in observations])),
                    "is_init": torch.full((batch, 1), step == 0),
                }, batch_size=[batch]).update(memory)
                with torch.no_grad():
                    out = agent.exploration_policy(td)
                memory = out.exclude("state", "occupancy", "action", "is_init")
                for world, action in zip(worlds, out["action"].numpy()):
                    world.step(action)
            for world, (x, y, yaw) in zip(worlds, starts):
                dx, dy = world.position[0] - x, world.position[1] - y
                forward = math.cos(yaw) * dx + math.sin(yaw) * dy
                left = math.cos(yaw) * dy - math.sin(yaw) * dx
                distances.append(math.hypot(dx, dy))
                bearings.append(abs(math.degrees(math.atan2(left, forward))))
    finally:
        for world in worlds:
            world.close()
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
    for name, noise in SETTINGS.items():
        r = spread(noise, args.trials, args.steps)
        print(f"| {name} | {r['distance']:.2f} | {r['bearing_median']:.0f} | {r['bearing_p90']:.0f} | "
              f"{r['beyond_45']:.2f} |")


if __name__ == "__main__":
    main()
