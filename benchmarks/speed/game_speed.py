"""Turns per second of the teacher-student game against the bare world it runs on.

The game (``amtc.envs.teacher_student_v0.raw_env`` with the paper's defaults) is stepped under
seeded random actions, with ``observe()`` of the acting agent each turn as a policy would; it
resets when its episode ends. The world alone (``CarWorld``) is stepped under the same actions,
with ``state()`` and ``occupancy()`` each step, and a ``reset()`` every ``teacher_steps +
student_steps`` steps, the length of a trial the random student fails, as the game resets for
each trial: so both cars spend as much time in free space (not pinned against a wall, where
contacts make physics dearer) and both pay for new start states, and the difference is what the
game itself adds. Both run in one process, alternating; times are this process's CPU time, so
other load on the machine disturbs them less than wall time would. The rates are medians over
repeats, the overhead the median of the per-repeat ratios. The game should add at most 15% to the world's step time.

    python -m benchmarks.speed.game_speed --repeats 5 --steps 3000
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from amtc.envs.car import ACTION_HIGH, ACTION_LOW
from amtc.envs.teacher_student_v0 import raw_env
from amtc.envs.world import CarWorld

SEED = 0


def random_actions(steps: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(ACTION_LOW, ACTION_HIGH, size=(steps, 2)).astype(np.float32)


def time_world(world: CarWorld, actions: np.ndarray, reset_every: int) -> float:
    """Seconds to step the bare world through ``actions`` and build its observation each step."""
    start = time.process_time()
    for index, action in enumerate(actions):
        if index % reset_every == 0:
            world.reset()
        world.step(action)
        world.state()
        world.occupancy()
    return time.process_time() - start


def time_game(game: raw_env, actions: np.ndarray) -> float:
    """Seconds to play ``actions`` as turns of the game, observing the acting agent each turn."""
    start = time.process_time()
    for action in actions:
        if not game.agents:
            game.reset()
        agent = game.agent_selection
        game.observe(agent)
        if game.terminations[agent] or game.truncations[agent]:
            game.step(None)
        else:
            game.step(action)
    return time.process_time() - start


def measure(repeats: int = 5, steps: int = 3000) -> dict:
    """Median turns per second of the game and of the world alone, and the game's overhead."""
    if repeats < 1 or steps < 1:
        raise ValueError(f"repeats and steps must be >= 1, got {repeats} and {steps}")
    world = CarWorld(seed=SEED)
    game = raw_env()
    game.reset(seed=SEED)
    trial_steps = game.teacher_steps + game.student_steps
    world_times, game_times = [], []
    try:
        for repeat in range(repeats):
            actions = random_actions(steps, SEED + repeat)
            world_times.append(time_world(world, actions, trial_steps))
            game_times.append(time_game(game, actions))
    finally:
        world.close()
        game.close()
    world_seconds = statistics.median(world_times)
    game_seconds = statistics.median(game_times)
    ratios = [game / world for game, world in zip(game_times, world_times)]
    return {
        "repeats": repeats,
        "steps": steps,
        "world_steps_per_s": steps / world_seconds,
        "game_turns_per_s": steps / game_seconds,
        "world_us_per_step": 1e6 * world_seconds / steps,
        "game_us_per_turn": 1e6 * game_seconds / steps,
        "overhead": statistics.median(ratios) - 1.0,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats (median is reported)")
    parser.add_argument("--steps", type=int, default=3000, help="steps per repeat")
    args = parser.parse_args(argv)
    result = measure(args.repeats, args.steps)
    print(f"Median of {result['repeats']} x {result['steps']} steps, random actions\n")
    print("| run | steps/s | us/step |")
    print("|---|---:|---:|")
    print(f"| world (step + state + occupancy) | {result['world_steps_per_s']:.0f} "
          f"| {result['world_us_per_step']:.1f} |")
    print(f"| game (observe + step) | {result['game_turns_per_s']:.0f} "
          f"| {result['game_us_per_turn']:.1f} |")
    print(f"\nGame overhead over the world: {100 * result['overhead']:+.1f}% (goal: at most +15%)")


if __name__ == "__main__":
    main()
