"""Collection: one policy that routes each game's turn to the acting agent, and the collector.

Every row of :class:`amtc.torchrl_env.TeacherStudentBatchEnv` is a turn of one agent: teacher
``k`` in the teacher phase, the student in the student phase. :class:`CurriculumPolicy` runs each
agent's (exploration) policy once on all rows where that agent acts, so one network call per
agent serves every game.
"""

from __future__ import annotations

from typing import Mapping

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector

from amtc.torchrl_env import TeacherStudentBatchEnv

STUDENT_GROUP = "student"


def teacher_group(index: int) -> str:
    return f"teacher_{index}"


class UniformPolicy(TensorDictModuleBase):
    """Actions drawn uniformly from the box (random teachers, warm-up), from torch's seeded RNG."""

    def __init__(self, low, high):
        super().__init__()
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))
        self.in_keys = []
        self.out_keys = ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        noise = torch.rand(*tensordict.batch_size, self.low.shape[-1], device=self.low.device)
        return tensordict.set("action", self.low + (self.high - self.low) * noise)


class CurriculumPolicy(TensorDictModuleBase):
    """Writes ``action`` for every row from the policy of the agent whose turn it is.

    ``policies`` maps ``teacher_{k}`` and ``student`` to TensorDict modules reading flat
    ``state`` / ``occupancy`` and writing ``action``.
    """

    def __init__(self, policies: Mapping[str, TensorDictModuleBase], n_teachers: int,
                 device: torch.device | str = "cpu"):
        super().__init__()
        self.policies = dict(policies)
        self.n_teachers = n_teachers
        self.device = torch.device(device)
        self.in_keys = [("teacher", "state"), ("teacher", "occupancy"), ("student", "state"),
                        ("student", "occupancy"), "phase", "teacher_index"]
        self.out_keys = ["action"]

    def _act(self, group: str, view: str, tensordict: TensorDictBase, mask: torch.Tensor,
             action: torch.Tensor) -> None:
        if not bool(mask.any()):
            return
        rows = TensorDict(
            {"state": tensordict[view, "state"][mask], "occupancy": tensordict[view, "occupancy"][mask]},
            batch_size=[int(mask.sum())],
        ).to(self.device)
        action[mask] = self.policies[group](rows)["action"].to(action.device, torch.float32)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        phase = tensordict["phase"]
        action = torch.zeros(*phase.shape, 2, device=phase.device)
        for k in range(self.n_teachers):
            mask = (phase == 0) & (tensordict["teacher_index"] == k)
            self._act(teacher_group(k), "teacher", tensordict, mask, action)
        self._act(STUDENT_GROUP, "student", tensordict, phase == 1, action)
        tensordict.set("action", action)
        return tensordict


def make_collector(env: TeacherStudentBatchEnv, policy: CurriculumPolicy,
                   frames_per_batch: int) -> Collector:
    """A TorchRL collector over the batched games; ``frames_per_batch`` counts turns of all games."""
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=-1,
        split_trajs=False,
        auto_register_policy_transforms=False,
    )
