"""The row format: what one turn of one game looks like to TorchRL, defined once.

A row is one turn of one game. :class:`amtc.rollout.shards.GameShard` makes rows (a dict of
numbers, its views written into the batch's view arrays), :func:`stack_rows` turns a list of rows
into the batch env's TensorDict, and :func:`row_spec` is that TensorDict's spec.

Keys of each row (batch ``[num_games]``), at the root (the state an agent acts in) and under
``"next"`` (after its action):

- ``("teacher", "state" | "occupancy")``: the teachers' view (7,) / (2, 75, 75); under ``next``
  on a teacher's last step, the car where it set its goal (its part of the trial is over).
- ``("student", "state" | "occupancy")``: the student's view (9,) / (3, 75, 75); under ``next``
  on the attempt's last step, where the attempt ended (before the next trial starts).
- ``phase`` (0 teacher, 1 student), ``teacher_index`` (acting or goal-setting teacher),
  ``trial`` (index in the episode); ``is_init`` (bool): the acting agent's first turn of the
  trial, where temporally correlated exploration noise starts afresh (TorchRL's ``is_init``
  convention, per agent turn rather than per episode).
- ``trial_done``, ``success``, ``student_reward``, ``teacher_reward``, ``final_distance``: the
  trial's outcome, set on the step that ends it; ``episode_done``: the step ends an episode
  (N * m trials).
- ``action`` (2,): the acting agent's action. ``reward`` is the student's reward; ``done`` /
  ``terminated`` mark where the game must be reset: the end of an episode, or in the
  no-curriculum games the end of each trial (so ``next`` keeps where the attempt ended and the
  reset brings the next goal).

Only the views the data reads are built: under ``next``, the view of the agent that acted and
of the agent that acts next; the root is the previous ``next``, so it holds the acting agent's
view (the one ``phase`` names). Any other view is zeros (in the no-curriculum games the teacher
view always is).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Composite, Unbounded

from amtc.envs.raster import MAP_PIXELS
from amtc.envs.worlds import WorldSpec, world_spec

STUDENT_GROUP = "student"
"""The student's group: its views, its policy and its agent."""


def teacher_group(index: int) -> str:
    """Teacher ``index``'s group name (its policy and agent); its views are under ``"teacher"``."""
    return f"teacher_{index}"


def view_shapes(spec: WorldSpec | None = None) -> dict[str, tuple[int, int]]:
    """State size and map channels of each group's view in ``spec``'s world (None: the default
    world's): the teachers see the body's state and [body, obstacles], the student the state and
    the goal and [body, obstacles, goal]."""
    spec = world_spec() if spec is None else spec
    return {"teacher": (spec.state_dim, 2), "student": (spec.state_dim + 2, 3)}


VIEW_SHAPES = view_shapes()
"""The default world's view shapes."""

Views = dict[str, dict[str, np.ndarray]]


def view_bytes(num_games: int, spec: WorldSpec | None = None) -> int:
    """Bytes :func:`view_arrays` lays out for ``num_games`` games."""
    return sum(num_games * (4 * size + channels * MAP_PIXELS * MAP_PIXELS)
               for size, channels in view_shapes(spec).values())


def view_arrays(num_games: int, buffer=None, spec: WorldSpec | None = None) -> Views:
    """``{group: {"state": (n, S) float32, "occupancy": (n, C, 75, 75) uint8}}`` for both
    groups, laid out in ``buffer`` (e.g. shared memory) in a fixed order, or zeros if None."""
    views: Views = {}
    offset = 0
    for group, (size, channels) in view_shapes(spec).items():
        shapes = {"state": ((num_games, size), np.float32),
                  "occupancy": ((num_games, channels, MAP_PIXELS, MAP_PIXELS), np.uint8)}
        views[group] = {}
        for key, (shape, dtype) in shapes.items():
            if buffer is None:
                views[group][key] = np.zeros(shape, dtype)
            else:
                views[group][key] = np.ndarray(shape, dtype, buffer=buffer, offset=offset)
                offset += int(np.prod(shape)) * np.dtype(dtype).itemsize
    return views


def slice_views(views: Views, start: int, stop: int) -> Views:
    return {group: {key: array[start:stop] for key, array in arrays.items()}
            for group, arrays in views.items()}


def turn_row(turn, *, teacher_observed: bool, student_observed: bool) -> dict:
    """A game's row before its turn is played: ``turn`` (phase, teacher index, trial, is_init),
    which views were observed, and the outcome fields neutral (a step that ends a trial sets them)."""
    return {
        "teacher": teacher_observed, "student": student_observed, "phase": turn.phase,
        "teacher_index": turn.teacher_index, "trial": turn.trial, "is_init": turn.is_init,
        "trial_done": False, "success": False, "episode_done": False, "student_reward": 0.0,
        "teacher_reward": 0.0, "final_distance": 0.0,
    }


def row_spec(num_games: int, device, spec: WorldSpec | None = None) -> Composite:
    maps = lambda channels: Bounded(  # noqa: E731
        0, 1, shape=(num_games, channels, MAP_PIXELS, MAP_PIXELS), dtype=torch.uint8, device=device
    )
    flag = lambda: Unbounded(shape=(num_games, 1), dtype=torch.bool, device=device)  # noqa: E731
    number = lambda: Unbounded(shape=(num_games, 1), dtype=torch.float32, device=device)  # noqa: E731
    index = lambda: Unbounded(shape=(num_games,), dtype=torch.int64, device=device)  # noqa: E731
    views = {
        group: Composite(state=Unbounded(shape=(num_games, size), device=device), occupancy=maps(channels),
                         shape=(num_games,))
        for group, (size, channels) in view_shapes(spec).items()
    }
    return Composite(
        **views,
        phase=index(), teacher_index=index(), trial=index(), is_init=flag(),
        trial_done=flag(), success=flag(), episode_done=flag(),
        student_reward=number(), teacher_reward=number(), final_distance=number(),
        shape=(num_games,),
    )


def stack_rows(rows: list[dict], views: Views, device, done: list[bool] | None = None) -> TensorDict:
    """The rows as one TensorDict, with ``reward`` / ``done`` / ``terminated`` from ``done``.

    Each view is a copy of the shards' view arrays, zeroed where the row did not observe it,
    and the TensorDict is built once, on the env's device (a nested build or a ``.to`` pass
    costs several times more). The arrays are new each step: the collector keeps every
    step's tensors until it stacks the batch.
    """
    n = len(rows)
    stacked = {}
    for group, arrays in views.items():
        unobserved = [i for i, row in enumerate(rows) if not row[group]]
        view = {}
        for key, array in arrays.items():
            copy = array.copy()
            copy[unobserved] = 0
            view[key] = torch.from_numpy(copy)
        stacked[group] = view
    index = torch.tensor([(r["phase"], r["teacher_index"], r["trial"]) for r in rows],
                         dtype=torch.int64)
    flags = torch.tensor([(r["trial_done"], r["success"], r["episode_done"], r["is_init"])
                          for r in rows], dtype=torch.bool)
    numbers = torch.tensor([(r["student_reward"], r["teacher_reward"], r["final_distance"])
                            for r in rows], dtype=torch.float32)
    done_flags = torch.tensor([False] * n if done is None else done, dtype=torch.bool).reshape(n, 1)
    td = TensorDict(
        {
            **stacked,
            "phase": index[:, 0], "teacher_index": index[:, 1], "trial": index[:, 2],
            "trial_done": flags[:, 0:1], "success": flags[:, 1:2], "episode_done": flags[:, 2:3],
            "is_init": flags[:, 3:4],
            "student_reward": numbers[:, 0:1], "teacher_reward": numbers[:, 1:2],
            "final_distance": numbers[:, 2:3],
            "done": done_flags, "terminated": done_flags.clone(),
        },
        batch_size=[n], device=device,
    )
    if done is not None:
        td.set("reward", numbers[:, 0:1].clone())
    return td
