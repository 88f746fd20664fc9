"""The trial's start pose as a teacher input (``network.teacher_start``).

A teacher's state says where the car is, not where its trial began, and every trial begins at a
random pose. So a teacher cannot aim its goal at a place relative to the start (behind it, where
the student fails most): whatever it learns, it can only learn as a function of the car's current
state. With ``network.teacher_start`` its networks also read the start pose ``[x0, y0, yaw0/pi]``,
its own state on the trial's first step, appended to ``state`` (10 entries):

- in collection, :class:`RememberStart` keeps it as policy memory, taken afresh on each of the
  teacher's turns where ``is_init`` is set (its first turn of a trial);
- in replay, :func:`with_start` appends it to ``state`` and ``next.state`` of the teacher's
  transitions of one trial.

With ``network.car_frame`` the start takes the goal's place (entries 7 and 8) in the car-frame
features: the start seen from the car [forward, left, distance] and, with ``network.goal_bearing``,
its bearing. Nothing else sees it: the student's inputs, the traces it clones and the teacher's
drives stored as student transitions keep the paper's state.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

START_ENTRIES = (0, 1, 4)
"""Where x, y and yaw / pi sit in a state."""

START_DIM = len(START_ENTRIES)


def start_pose(state: torch.Tensor) -> torch.Tensor:
    """(..., 3) ``[x, y, yaw / pi]`` of states (..., 7 or more)."""
    return state[..., list(START_ENTRIES)]


def with_start(transitions: TensorDict) -> TensorDict:
    """A teacher's transitions of one trial [T] (time order, the first at the start), with the start
    pose appended to ``state`` and ``next.state``; ``transitions`` itself is left as it was."""
    start = start_pose(transitions["state"][:1]).expand(transitions.shape[0], START_DIM)
    extended = transitions.clone(recurse=False)
    extended.set("state", torch.cat([transitions["state"], start], -1))
    extended.set(("next", "state"), torch.cat([transitions["next", "state"], start], -1))
    return extended


class RememberStart(TensorDictModuleBase):
    """Collection: appends the start pose to a teacher's ``state`` before its policy acts.

    Reads ``state``, ``is_init`` and its memory ``start`` (absent on the policy's first call, where
    the current state is taken); writes ``start`` and the extended ``state``.
    """

    def __init__(self):
        super().__init__()
        self.in_keys = ["state", "is_init", "start"]
        self.out_keys = ["state", "start"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = tensordict["state"]
        here = start_pose(state)
        remembered = tensordict.get("start", None)
        if remembered is None:
            start = here
        else:
            start = torch.where(tensordict["is_init"].reshape(-1, 1), here, remembered)
        tensordict.set("start", start)
        return tensordict.set("state", torch.cat([state, start], -1))
