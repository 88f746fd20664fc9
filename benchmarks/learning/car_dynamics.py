"""Top speed and turning radius of the car, measured in the empty arena.

Run: ``python -m benchmarks.learning.car_dynamics``. Speeds are medians over the second half of a
300-step (10 s) drive; the turning radius is speed / yaw rate (medians over that half) while
driving at full lock (0.6 rad).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from amtc.envs.world import CarWorld


def drive(world: CarWorld, throttle: float, steer: float, steps: int = 300) -> tuple[float, float]:
    """(median speed m/s, radius m) of the steady part of a drive with a fixed action."""
    world.reset(options={"pose": (0.0, 0.0, 0.0)})
    yaws, speeds = [], []
    for _ in range(steps):
        world.step([throttle, steer])
        state = world.state()
        yaws.append(state[4] * math.pi)
        speeds.append(math.hypot(state[5], state[6]))
    speed = float(np.median(speeds[steps // 2:]))
    yaw_rate = np.median(np.abs(np.diff(np.unwrap(yaws))[steps // 2:])) * 30.0
    radius = speed / yaw_rate if yaw_rate > 1e-6 else math.inf
    return speed, float(radius)


def measure() -> dict[str, float]:
    world = CarWorld(layout="empty", seed=0)
    top_speed, _ = drive(world, 1.0, 0.0, steps=120)
    half_speed, _ = drive(world, 0.5, 0.0, steps=120)
    _, radius_full = drive(world, 1.0, 0.6)
    _, radius_half = drive(world, 0.5, 0.6)
    world.close()
    return {
        "top_speed": top_speed,
        "half_throttle_speed": half_speed,
        "turning_radius_full_throttle": radius_full,
        "turning_radius_half_throttle": radius_half,
    }


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    for name, value in measure().items():
        print(f"{name}: {value:.2f}")


if __name__ == "__main__":
    main()
