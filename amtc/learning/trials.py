"""Per-agent transitions from collected trials, and the replay buffers that hold them.

The collector hands over time-ordered rows of several games (see :mod:`amtc.rollout.batch_env` for the
keys). A teacher's reward is known only when the student's attempt ends, long after its last
action, so rows are held back per game until their trial is complete. A complete trial then
gives:

- teacher transitions (state 7, map 2 x 75 x 75): reward 0 on every step but the last, which
  gets the trial's teacher reward and is terminal (the teacher's part of the trial ends there);
- student transitions (state 9, map 3 x 75 x 75): the sparse reward on the attempt's last step,
  terminal on success, truncated (bootstrapped) when its steps ran out, with ``teacher_index``,
  the teacher who set the goal;
- trace rows for behaviour cloning: the teacher's recorded (state, action) pairs relabelled
  with the goal it reached, in the student's shape: ``|| pi_S(s_t, g) - a_t ||^2``.

Buffers are TorchRL ``TensorDictReplayBuffer`` s on ``LazyTensorStorage`` (maps stay uint8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict

from amtc.envs import raster
from amtc.envs.rules import TEACHER_PHASE
from amtc.envs.worlds import WorldSpec, world_spec
from amtc.learning.replay import without_maps


@dataclass
class TrialRecord:
    """What one finished trial tells the logger (and ``trials.csv``)."""

    teacher_index: int
    success: bool
    student_reward: float
    teacher_reward: float
    goal_distance: float
    student_steps: int
    teacher_steps: int
    game: int = 0
    """The game (of the collector's batch) that played it."""
    trial: int = 0
    """Its index in its episode."""
    ends_episode: bool = False
    """Whether it was the last trial of its episode."""
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The student's start pose (x, y, heading in rad; 0 for a body without one)."""
    goal: tuple[float, float] = (0.0, 0.0)
    """The goal (x, y)."""
    final_distance: float = 0.0
    """The student's distance to the goal when its attempt ended (m)."""
    goal_blocked: bool | None = None
    """Whether a box stands on the straight way from the start to the goal, read off the trial's
    obstacle map (:func:`amtc.envs.raster.segment_crosses`); None when the trial kept no maps."""


@dataclass
class Trial:
    teacher: TensorDict | None
    student: TensorDict
    trace: TensorDict | None
    record: TrialRecord


def _transitions(rows: TensorDict, group: str, reward: torch.Tensor, terminated: torch.Tensor,
                 truncated: torch.Tensor) -> TensorDict:
    return TensorDict(
        {
            "state": rows[group, "state"],
            "occupancy": rows[group, "occupancy"],
            "action": rows["action"],
            "next": {
                "state": rows["next", group, "state"],
                "occupancy": rows["next", group, "occupancy"],
                "reward": reward,
                "terminated": terminated,
                "truncated": truncated,
                "done": terminated | truncated,
            },
        },
        batch_size=rows.batch_size,
    )


def split_trial(rows: TensorDict, game: int = 0, world: WorldSpec | None = None) -> Trial:
    """Transitions of one complete trial: ``rows`` [L] in time order, the last ending it, played
    by ``game`` in ``world`` (None: the default world, the car)."""
    world = world_spec() if world is None else world
    end = rows[-1]
    teacher_mask = rows["phase"] == TEACHER_PHASE
    student_rows = rows[~teacher_mask]
    teacher_rows = rows[teacher_mask]
    length = student_rows.shape[0]
    success = bool(end["next", "success"].item())
    last = torch.zeros(length, 1, dtype=torch.bool)
    last[-1] = True
    student = _transitions(
        student_rows, "student", student_rows["next", "student_reward"],
        terminated=last & success, truncated=last & (not success),
    )
    student["teacher_index"] = student_rows["teacher_index"]
    first = student_rows[0]["student", "state"]
    goal, start = first[-2:], first[:2]
    heading = 0.0 if world.heading is None else float(first[world.heading]) * math.pi
    teacher = trace = None
    n_teacher = teacher_rows.shape[0]
    if n_teacher:
        teacher_reward = torch.zeros(n_teacher, 1)
        teacher_reward[-1] = end["next", "teacher_reward"]
        terminal = torch.zeros(n_teacher, 1, dtype=torch.bool)
        terminal[-1] = True
        teacher = _transitions(
            teacher_rows, "teacher", teacher_reward,
            terminated=terminal, truncated=torch.zeros_like(terminal),
        )
        goal_channel = student_rows[0]["student", "occupancy"][2:3]
        trace = TensorDict(
            {
                "state": torch.cat([teacher_rows["teacher", "state"], goal.expand(n_teacher, 2)], -1),
                "occupancy": torch.cat(
                    [teacher_rows["teacher", "occupancy"], goal_channel.expand(n_teacher, -1, -1, -1)], 1
                ),
                "action": teacher_rows["action"],
            },
            batch_size=[n_teacher],
        )
    record = TrialRecord(
        teacher_index=int(end["teacher_index"].item()),
        success=success,
        student_reward=float(end["next", "student_reward"].item()),
        teacher_reward=float(end["next", "teacher_reward"].item()),
        goal_distance=float(torch.linalg.vector_norm(goal - start).item()),
        student_steps=length,
        teacher_steps=n_teacher,
        game=game,
        trial=int(end["trial"].item()),
        ends_episode=bool(end["next", "episode_done"].item()),
        start=(float(first[0]), float(first[1]), heading),
        goal=(float(goal[0]), float(goal[1])),
        final_distance=float(end["next", "final_distance"].item()),
        goal_blocked=_goal_blocked(student_rows[0]["student", "occupancy"], start, goal,
                                   raster.CAR if world is None else world.raster()),
    )
    return Trial(teacher, student, trace, record)


def _goal_blocked(occupancy: torch.Tensor, start: torch.Tensor, goal: torch.Tensor,
                  map_raster: raster.Raster) -> bool | None:
    """From the student's first map [body, obstacles, goal], drawn on ``map_raster``; None when
    the maps were dropped."""
    if occupancy.shape[-1] != raster.MAP_PIXELS:
        return None
    return map_raster.segment_crosses(occupancy[1].cpu().numpy(), start.tolist(), goal.tolist())


class TrialAssembler:
    """Cuts the collector's [games, time] batches into complete trials, game by game.

    Rows of a trial still in progress are kept as copied chunks and joined once, when the trial
    ends (joining them at every batch would copy a long trial's maps over and over). With
    ``keep_maps`` False (networks that read no map) the maps are dropped as the batch comes in
    (:func:`amtc.learning.replay.without_maps`), so they are never copied; what is stored is the same.
    """

    def __init__(self, num_games: int, keep_maps: bool = True, world: WorldSpec | None = None):
        self._pending: list[list[TensorDict]] = [[] for _ in range(num_games)]
        self.keep_maps = keep_maps
        self.world = world

    def add(self, batch: TensorDict) -> list[Trial]:
        """Trials completed in ``batch`` [games, time]; rows of unfinished trials are kept."""
        if batch.ndim != 2 or batch.shape[0] != len(self._pending):
            raise ValueError(f"expected a batch [{len(self._pending)}, time], got {tuple(batch.shape)}")
        if not self.keep_maps:
            batch = without_maps(batch)
        trials = []
        for game in range(batch.shape[0]):
            rows = batch[game]
            ends = rows["next", "trial_done"].reshape(-1).nonzero().reshape(-1).tolist()
            start = 0
            for end in ends:
                chunks = [*self._pending[game], rows[start : end + 1]]
                self._pending[game] = []
                trials.append(split_trial(torch.cat(chunks) if len(chunks) > 1 else chunks[0], game, self.world))
                start = end + 1
            if start < rows.shape[0]:
                self._pending[game].append(rows[start:].clone())
        return trials

    def state_dict(self) -> dict:
        """Rows of unfinished trials, game by game (for an exact resume)."""
        return {"pending": [[chunk.clone() for chunk in chunks] for chunks in self._pending]}

    def load_state_dict(self, state: dict) -> None:
        if len(state["pending"]) != len(self._pending):
            raise ValueError(f"saved assembler has {len(state['pending'])} games, this one {len(self._pending)}")
        keep = (lambda chunk: chunk.clone()) if self.keep_maps else without_maps
        self._pending = [[keep(chunk) for chunk in chunks] for chunks in state["pending"]]
