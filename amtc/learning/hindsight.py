"""Hindsight relabelling of the student's attempts: each attempt also teaches the goals it reached.

A missed goal gives the student nothing but zeros under sparse rewards. Hindsight experience
replay (Andrychowicz et al., 2017, the "future" strategy) stores each transition of an attempt
``k`` more times, each with a goal the car actually reached later in the same attempt. For a
relabelled goal g':

- the goal (the student's state's last two entries, ``state[7:9]`` for the car) in ``state``
  and ``next.state`` becomes g', and the goal channel of both maps becomes
  the disc of radius ``success_radius`` around g', drawn with the world's own raster
  (:func:`amtc.envs.raster.draw_disc`), so a relabelled sample looks exactly as the world would
  have drawn it;
- the reward is the game's: ``success_reward`` if the car, after the step, lies within
  ``success_radius`` of g' (:func:`amtc.envs.rules.reached`), else ``failure_reward``; the
  transition is terminal exactly then.

With ``her.traces`` the teacher's drive of each trial is stored as student transitions too
(:meth:`HindsightRelabeller.drive`): it starts where the student starts and ends where the goal was
set (``game.goal_offset`` moves the goal off it), so it is an attempt that reached its goal, with
the teacher's actions; its hindsight copies follow. Trace BC clones the same actions; the drive
lets the critic learn their value too.

Relabelled goals are drawn from the global torch RNG, which the trainer seeds and checkpoints, so
the same seed gives the same buffer.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from amtc.envs import raster
from amtc.envs.rules import reached_all

GOAL = slice(-2, None)
"""Where the goal sits in the student's state."""

GOAL_CHANNEL = 2
"""The goal disc's channel in the student's map."""


class HindsightRelabeller:
    """``relabel(attempt)``: ``k`` relabelled copies of every transition of one attempt;
    ``drive(teacher, attempt)``: a teacher's drive as student transitions towards its goal."""

    def __init__(self, k: int, success_radius: float, success_reward: float, failure_reward: float,
                 map_raster: raster.Raster = raster.CAR):
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise ValueError(f"k must be an int >= 0, got {k!r}")
        self.k = k
        self.success_radius = float(success_radius)
        self.success_reward = float(success_reward)
        self.failure_reward = float(failure_reward)
        self.map_raster = map_raster
        """The raster the world draws its maps on (:meth:`amtc.envs.worlds.WorldSpec.raster`)."""

    def goals(self, length: int) -> torch.Tensor:
        """int64 [length, k]: for step t, the k later steps (t included) whose positions become goals."""
        offsets = torch.rand(length, self.k)
        remaining = torch.arange(length, 0, -1, dtype=torch.float64)[:, None]
        return torch.arange(length)[:, None] + (offsets * remaining).long()

    def _disc(self, goal: np.ndarray) -> np.ndarray:
        grid = np.zeros((raster.MAP_PIXELS, raster.MAP_PIXELS), dtype=np.uint8)
        self.map_raster.draw_disc(grid, float(goal[0]), float(goal[1]), self.success_radius)
        return grid

    def relabel(self, attempt: TensorDict) -> TensorDict:
        """The relabelled transitions of ``attempt`` [L] (student transitions in time order),
        ``k * L`` of them, step by step (the k copies of step 0 first)."""
        length = attempt.shape[0]
        chosen = self.goals(length).reshape(-1)
        steps = torch.arange(length).repeat_interleave(self.k)
        return self._toward(attempt[steps].clone(), attempt["next", "state"][:, :2][chosen])

    def drive(self, teacher: TensorDict, attempt: TensorDict) -> TensorDict:
        """The teacher's drive of a trial as student transitions towards the goal it set.

        ``teacher`` [T]: the teacher's transitions (state 7, map 2 channels); ``attempt``: the
        student's transitions of the same trial, whose first state and map give the goal. The
        drive starts where the attempt starts, so it is an attempt the student could have made;
        success, reward and terminal follow the goal as in :meth:`relabel`.
        """
        length = teacher.shape[0]
        goal = attempt["state"][0, GOAL]
        goal_column = goal.expand(length, 2)
        drive = TensorDict(
            {
                "state": torch.cat([teacher["state"], goal_column], -1),
                "action": teacher["action"],
                "teacher_index": attempt["teacher_index"][:1].expand(length, *attempt["teacher_index"].shape[1:]),
                "next": {"state": torch.cat([teacher["next", "state"], goal_column], -1)},
            },
            batch_size=[length],
        )
        goal_maps = attempt["occupancy"][:1, GOAL_CHANNEL:GOAL_CHANNEL + 1].expand(length, -1, -1, -1)
        for key in ("occupancy", ("next", "occupancy")):
            drive.set(key, torch.cat([teacher.get(key), goal_maps], 1))
        return self._toward(drive, goal_column.clone(), draw=False)

    def _toward(self, transitions: TensorDict, goals: torch.Tensor, draw: bool = True) -> TensorDict:
        """``transitions`` [n] with goal ``goals`` [n, 2] in both states (and, with ``draw``,
        both maps' goal channels) and the reward and terminal the game gives for it."""
        transitions["state"][:, GOAL] = goals
        transitions["next", "state"][:, GOAL] = goals
        maps = transitions.get("occupancy")
        if draw and maps.shape[-1] == raster.MAP_PIXELS:
            discs = torch.from_numpy(np.stack([self._disc(goal) for goal in goals.numpy()]))
            maps[:, GOAL_CHANNEL] = discs
            transitions["next", "occupancy"][:, GOAL_CHANNEL] = discs
        positions = transitions["next", "state"][:, :2]
        success = torch.from_numpy(reached_all(positions.numpy(), goals.numpy(), self.success_radius)).reshape(-1, 1)
        transitions["next", "reward"] = torch.where(success, self.success_reward,
                                                    self.failure_reward).to(torch.float32)
        transitions["next", "terminated"] = success
        transitions["next", "truncated"] = torch.zeros_like(success)
        transitions["next", "done"] = success.clone()
        return transitions
