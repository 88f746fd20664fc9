"""Playing a teacher-student game with seeded random actions, to check that a seed replays it."""

import numpy as np


def play(game, seed: int, turns: int = 200, low: float = -1.0, high: float = 1.0) -> list:
    """(agent, state, reward) of each of ``turns`` turns from ``reset(seed=seed)``, the actions
    uniform in [low, high] from a generator of their own."""
    game.reset(seed=seed)
    rng, seen = np.random.default_rng(0), []
    for agent in game.agent_iter(max_iter=turns):
        observation, reward, terminated, truncated, _ = game.last()
        seen.append((agent, observation["state"].copy(), reward))
        game.step(None if terminated or truncated else rng.uniform(low, high, 2).astype(np.float32))
    return seen


def same_play(first: list, second: list) -> bool:
    return len(first) == len(second) and all(
        a == b and np.array_equal(x, y) and r == s for (a, x, r), (b, y, s) in zip(first, second))
