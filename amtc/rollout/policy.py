"""Collection: one policy that routes each game's turn to the acting agent, and the collector.

Every row of :class:`amtc.rollout.batch_env.TeacherStudentBatchEnv` is a turn of one agent: teacher
``k`` in the teacher phase, the student in the student phase. :class:`CurriculumPolicy` runs each
agent's (exploration) policy once on all rows where that agent acts, so one network call per
agent serves every game.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from amtc.envs.rules import TEACHER_PHASE
from amtc.rollout.rows import STUDENT_GROUP, teacher_group

_POLICY_IO_KEYS = {"state", "occupancy", "is_init", "action"}
"""What a policy reads and writes; any other entry it writes is its memory."""


class UniformPolicy(TensorDictModuleBase):
    """Actions drawn uniformly from the box (random teachers, warm-up), from torch's seeded RNG."""

    def __init__(self, low, high):
        super().__init__()
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))
        self.in_keys = []
        self.out_keys = ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict.set("action", self._draw(tensordict.batch_size))

    def act_tensors(self, state, occupancy, is_init, memory) -> tuple[torch.Tensor, dict]:
        """``forward`` on plain tensors (:class:`CurriculumPolicy` calls policies that have it so)."""
        return self._draw(state.shape[:-1]), {}

    def _draw(self, rows) -> torch.Tensor:
        noise = torch.rand(*rows, self.low.shape[-1], device=self.low.device)
        return self.low + (self.high - self.low) * noise


class CurriculumPolicy(TensorDictModuleBase):
    """Writes ``action`` for every row from the policy of the agent whose turn it is.

    ``policies`` maps ``teacher_{k}`` and ``student`` to TensorDict modules reading flat
    ``state`` / ``occupancy`` (and ``is_init``) and writing ``action``, or to objects with the
    same policy on plain tensors, ``act_tensors(state, occupancy, is_init, memory) -> (action,
    memory)`` (:class:`amtc.learning.fast_exploration.FastExploration`, :class:`UniformPolicy`),
    which skip the TensorDict work. Whatever else a policy writes (the Ornstein-Uhlenbeck
    module's noise and step count) is its memory: kept here per group and game row and handed
    back on that row's next turn of the group, so temporally correlated noise runs on across
    turns and restarts where ``is_init`` is set.
    """

    def __init__(self, policies: Mapping[str, TensorDictModuleBase], n_teachers: int,
                 device: torch.device | str = "cpu"):
        super().__init__()
        self.policies = dict(policies)
        self.n_teachers = n_teachers
        self.device = torch.device(device)
        self.in_keys = [("teacher", "state"), ("teacher", "occupancy"), ("student", "state"),
                        ("student", "occupancy"), "phase", "teacher_index", "is_init"]
        self.out_keys = ["action"]
        self.memory: dict[str, dict[str, torch.Tensor]] = {}

    def _act(self, group: str, view: str, tensordict: TensorDictBase, rows: torch.Tensor,
             action: torch.Tensor) -> None:
        """Fill ``action`` at ``rows`` (integer indices) from ``group``'s policy on ``view``.

        Integer indices and ``index_select`` / ``index_copy_`` cost less than boolean masks, and
        the policy's input is built on its device directly (no ``.to`` pass over a TensorDict).
        """
        count = rows.numel()
        if count == 0:
            return
        state, occupancy = tensordict[view, "state"], tensordict[view, "occupancy"]
        if count != state.shape[0]:
            state, occupancy = state.index_select(0, rows), occupancy.index_select(0, rows)
        if state.device != self.device:
            state, occupancy = state.to(self.device), occupancy.to(self.device)
        is_init = None
        if "is_init" in tensordict.keys():
            is_init = tensordict["is_init"].index_select(0, rows).to(self.device)
        memory = self.memory.setdefault(group, {})
        local_rows = rows.to(self.device)
        policy = self.policies[group]
        if hasattr(policy, "act_tensors"):
            chosen, written = policy.act_tensors(
                state, occupancy, is_init, {key: value.index_select(0, local_rows) for key, value in memory.items()})
        else:
            inputs = TensorDict({"state": state, "occupancy": occupancy}, batch_size=[count])
            if is_init is not None:
                inputs["is_init"] = is_init
            for key, value in memory.items():
                inputs.set(key, value.index_select(0, local_rows))
            out = policy(inputs)
            chosen = out["action"]
            written = {key: out.get(key) for key in out.keys() - _POLICY_IO_KEYS}
        for key in written.keys() - memory.keys():
            value = written[key]
            memory[key] = value.new_zeros((action.shape[0], *value.shape[1:]))
        for key, value in memory.items():
            value.index_copy_(0, local_rows, written[key])
        action.index_copy_(0, rows, chosen.to(action.device, torch.float32))

    def memory_state_dict(self) -> dict:
        """The policies' per-row memory, for an exact resume."""
        return {group: {key: value.clone() for key, value in memory.items()}
                for group, memory in self.memory.items()}

    def load_memory_state_dict(self, state: dict) -> None:
        self.memory = {group: {key: value.to(self.device, copy=True) for key, value in memory.items()}
                       for group, memory in state.items()}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        phase = tensordict["phase"]
        # One integer per row: the acting teacher's index, or n_teachers for the student.
        acting = torch.where(phase == TEACHER_PHASE, tensordict["teacher_index"], self.n_teachers)
        action = torch.zeros(*phase.shape, 2, device=phase.device)
        for k in range(self.n_teachers):
            self._act(teacher_group(k), "teacher", tensordict, (acting == k).nonzero().view(-1), action)
        student_rows = (acting == self.n_teachers).nonzero().view(-1)
        self._act(STUDENT_GROUP, "student", tensordict, student_rows, action)
        tensordict.set("action", action)
        return tensordict
