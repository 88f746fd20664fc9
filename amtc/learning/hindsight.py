"""Hindsight relabelling of the student's attempts: each attempt also teaches the goals it reached.

A missed goal gives the student nothing but zeros under sparse rewards. Hindsight experience
replay (Andrychowicz et al., 2017, the "future" strategy) stores each transition of an attempt
``k`` more times, each with a goal the car actually reached later in the same attempt. For a
relabelled goal g':

- ``state[7:9]`` and ``next.state[7:9]`` become g', and the goal channel of both maps becomes
  the disc of radius ``success_radius`` around g', drawn with the world's own raster
  (:func:`amtc.envs.raster.draw_disc`), so a relabelled sample looks exactly as the world would
  have drawn it;
- the reward is the game's: ``success_reward`` if the car, after the step, lies within
  ``success_radius`` of g' (:func:`amtc.envs.rules.reached`), else ``failure_reward``; the
  transition is terminal exactly then.

Relabelled goals are drawn from the global torch RNG, which the trainer seeds and checkpoints, so
the same seed gives the same buffer.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from amtc.envs import raster
from amtc.envs.rules import reached

GOAL = slice(7, 9)
"""Where the goal sits in the student's state."""

GOAL_CHANNEL = 2
"""The goal disc's channel in the student's map."""


class HindsightRelabeller:
    """``relabel(attempt)``: ``k`` relabelled copies of every transition of one attempt."""

    def __init__(self, k: int, success_radius: float, success_reward: float, failure_reward: float):
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"k must be a positive int, got {k!r}")
        self.k = k
        self.success_radius = float(success_radius)
        self.success_reward = float(success_reward)
        self.failure_reward = float(failure_reward)

    def goals(self, length: int) -> torch.Tensor:
        """int64 [length, k]: for step t, the k later steps (t included) whose positions become goals."""
        offsets = torch.rand(length, self.k)
        remaining = torch.arange(length, 0, -1, dtype=torch.float64)[:, None]
        return torch.arange(length)[:, None] + (offsets * remaining).long()

    def _disc(self, goal: np.ndarray) -> np.ndarray:
        grid = np.zeros((raster.MAP_PIXELS, raster.MAP_PIXELS), dtype=np.uint8)
        raster.draw_disc(grid, float(goal[0]), float(goal[1]), self.success_radius)
        return grid

    def relabel(self, attempt: TensorDict) -> TensorDict:
        """The relabelled transitions of ``attempt`` [L] (student transitions in time order),
        ``k * L`` of them, step by step (the k copies of step 0 first)."""
        length = attempt.shape[0]
        chosen = self.goals(length).reshape(-1)
        steps = torch.arange(length).repeat_interleave(self.k)
        achieved = attempt["next", "state"][:, :2]
        new_goals = achieved[chosen]
        copies = attempt[steps].clone()
        copies["state"][:, GOAL] = new_goals
        copies["next", "state"][:, GOAL] = new_goals
        maps = copies.get("occupancy")
        if maps.shape[-1] == raster.MAP_PIXELS:
            discs = torch.from_numpy(np.stack([self._disc(goal) for goal in new_goals.numpy()]))
            maps[:, GOAL_CHANNEL] = discs
            copies["next", "occupancy"][:, GOAL_CHANNEL] = discs
        success = torch.tensor([reached(position, goal, self.success_radius)[0]
                                for position, goal in zip(achieved[steps].tolist(), new_goals.tolist())])
        success = success.reshape(-1, 1)
        copies["next", "reward"] = torch.where(success, self.success_reward, self.failure_reward).to(torch.float32)
        copies["next", "terminated"] = success
        copies["next", "truncated"] = torch.zeros_like(success)
        copies["next", "done"] = success.clone()
        return copies
