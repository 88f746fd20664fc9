"""Env steps per second of the world: physics alone, with the analytic maps, with camera maps.

(a) physics alone: the car's motors set and one ``stepSimulation`` per step;
(b) ``CarWorld.step`` plus both observations (``state()`` and ``occupancy()``);
(c) the same world with the 75 x 75 map taken by ``p.getCameraImage`` (the paper code's way).
Goals: (b) >= 80% of (a) and >= 5x (c). Run: ``python -m benchmarks.speed.world_speed``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pybullet as p

from amtc.envs.car import check_action
from amtc.envs.layouts import MAP_HALF
from amtc.envs.raster import MAP_PIXELS
from amtc.envs.world import CarWorld


def _physics_only(world: CarWorld, actions: np.ndarray) -> None:
    for action in actions:
        world.car.apply(check_action(action))
        p.stepSimulation(physicsClientId=world.client)


def _analytic(world: CarWorld, actions: np.ndarray) -> None:
    for action in actions:
        world.step(action)
        world.state()
        world.occupancy()


def _camera(world: CarWorld, actions: np.ndarray) -> None:
    view = p.computeViewMatrix([0, 0, 30], [0, 0, 0], [0, 1, 0], physicsClientId=world.client)
    fov = 2 * np.degrees(np.arctan(MAP_HALF / 30))
    projection = p.computeProjectionMatrixFOV(fov, 1.0, 1.0, 40.0, physicsClientId=world.client)
    for action in actions:
        world.step(action)
        world.state()
        p.getCameraImage(
            MAP_PIXELS, MAP_PIXELS, view, projection,
            renderer=p.ER_TINY_RENDERER, physicsClientId=world.client,
        )


MODES = {"physics": _physics_only, "analytic": _analytic, "camera": _camera}


def measure(repeats: int = 5, steps: int = 2000, seed: int = 0) -> dict[str, float]:
    """Median steps per second of each mode, interleaved over ``repeats`` rounds."""
    world = CarWorld(seed=seed)
    actions = np.random.default_rng(seed).uniform([0, -0.6], [1, 0.6], size=(steps, 2))
    rates: dict[str, list[float]] = {name: [] for name in MODES}
    for round_index in range(repeats):
        for name, run in MODES.items():
            world.reset(seed=seed + round_index)
            count = steps if name != "camera" else max(steps // 10, 50)
            start = time.perf_counter()
            run(world, actions[:count])
            rates[name].append(count / (time.perf_counter() - start))
    world.close()
    result = {name: statistics.median(values) for name, values in rates.items()}
    result["analytic_over_physics"] = result["analytic"] / result["physics"]
    result["analytic_over_camera"] = result["analytic"] / result["camera"]
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    r = measure(args.repeats, args.steps)
    print(f"| mode | steps/s (median of {args.repeats}) |\n|---|---|")
    print(f"| (a) physics alone | {r['physics']:.0f} |")
    print(f"| (b) world + state + analytic map | {r['analytic']:.0f} |")
    print(f"| (c) world + state + camera map | {r['camera']:.0f} |")
    print(f"\n(b)/(a) = {r['analytic_over_physics']:.2f} (goal >= 0.80); "
          f"(b)/(c) = {r['analytic_over_camera']:.1f}x (goal >= 5x)")


if __name__ == "__main__":
    main()
