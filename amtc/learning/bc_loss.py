"""The student's behaviour-cloning loss (``docs/method.md``), in the shape of a TorchRL loss.

``loss_bc = weight * mean over the batch of || pi_S(s, g) - a_target ||^2`` (squared L2 norm
over the action dimensions). The weight is already applied: the student's actor loss is
``TD3 loss_actor + loss_bc``. Two targets:

- ``"policy"``: ``a_target = pi_T(s)``, the current actor of the teacher T who set that row's goal
  (``teacher_index``), applied to the teacher's view of the student's observation: its state
  without the goal's two last entries (or the first ``teacher_state_dim``) and the first
  ``teacher_map_channels`` map channels (the goal channel dropped). Computed without gradient:
  teachers learn nothing here.
- ``"trace"``: ``a_target`` is the action recorded in the batch (the teacher's trace, relabelled
  with the goal it reached).

The teacher actors are referenced, not owned: they are neither in this module's parameters nor in
its state dict, and each row always sees the teacher's weights of the moment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

BC_TARGETS = ("policy", "trace")


class BCLoss(LossModule):
    """Behaviour cloning of the student actor towards a teacher's policy or recorded actions.

    Args:
        actor_network: the student actor (trained through this loss).
        teacher_actors: the teacher actors, indexed by ``teacher_index``; needed for ``"policy"``.

    Keyword Args:
        target: ``"policy"`` or ``"trace"`` (see the module docstring).
        weight: beta, the factor the mean squared distance is multiplied by (>= 0).
        teacher_state_dim: how many leading state entries a teacher sees. Defaults to None: all
            but the goal's two, in every world (the car's 7 of 9, PointMaze's 4 of 6).
        teacher_map_channels: how many leading map channels a teacher sees. Defaults to 2.

    The state and occupancy keys name both the batch entries and the inputs every actor reads;
    the action key names the actors' output and, for ``"trace"``, the recorded action.
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (``set_keys``).

        Attributes:
            state: the student's state vector (teacher state then goal). Defaults to ``"state"``.
            occupancy: the student's map (teacher channels then goal). Defaults to ``"occupancy"``.
            action: the actors' output key and the recorded action. Defaults to ``"action"``.
            teacher_index: int64 per row, the teacher who set the goal. Defaults to ``"teacher_index"``.
        """

        state: NestedKey = "state"
        occupancy: NestedKey = "occupancy"
        action: NestedKey = "action"
        teacher_index: NestedKey = "teacher_index"

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    out_keys = ["loss_bc", "bc_distance"]

    actor_network: TensorDictModule
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: TensorDictModule,
        teacher_actors: Sequence[TensorDictModule] = (),
        *,
        target: str,
        weight: float,
        teacher_state_dim: int | None = None,
        teacher_map_channels: int = 2,
    ) -> None:
        if target not in BC_TARGETS:
            raise ValueError(f"BCLoss target must be one of {BC_TARGETS}, got {target!r}")
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not weight >= 0:
            raise ValueError(f"BCLoss weight must be a number >= 0, got {weight!r}")
        teacher_actors = tuple(teacher_actors)
        if target == "policy" and not teacher_actors:
            raise ValueError("BCLoss target='policy' needs at least one teacher actor")
        if any(teacher is actor_network for teacher in teacher_actors):
            raise ValueError("BCLoss teacher_actors must not contain the student actor")
        if (teacher_state_dim is not None and teacher_state_dim <= 0) or teacher_map_channels <= 0:
            raise ValueError(
                f"teacher_state_dim and teacher_map_channels must be positive, got "
                f"{teacher_state_dim} and {teacher_map_channels}"
            )
        super().__init__()
        self._in_keys = None
        self.convert_to_functional(actor_network, "actor_network")
        self.teacher_actors = teacher_actors
        self.target = target
        self.weight = float(weight)
        self.teacher_state_dim = teacher_state_dim
        self.teacher_map_channels = teacher_map_channels

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        self._in_keys = None

    @property
    def in_keys(self):
        if self._in_keys is None:
            keys = [*self.actor_network.in_keys]
            if self.target == "trace":
                keys.append(self.tensor_keys.action)
            else:
                keys += [self.tensor_keys.state, self.tensor_keys.occupancy, self.tensor_keys.teacher_index]
            self._in_keys = list(dict.fromkeys(keys))
        return self._in_keys

    @in_keys.setter
    def in_keys(self, values):
        self._in_keys = values

    def _teacher_actions(self, tensordict: TensorDictBase, like: torch.Tensor) -> torch.Tensor:
        """pi_T(teacher view of row) for each row's teacher T, without gradient."""
        index = tensordict.get(self.tensor_keys.teacher_index)
        if index.shape != tensordict.batch_size:
            raise ValueError(
                f"BCLoss {self.tensor_keys.teacher_index!r} must have the batch shape "
                f"{tuple(tensordict.batch_size)}, got {tuple(index.shape)}"
            )
        if index.dtype.is_floating_point or index.dtype == torch.bool:
            raise ValueError(f"BCLoss {self.tensor_keys.teacher_index!r} must be integer, got {index.dtype}")
        if ((index < 0) | (index >= len(self.teacher_actors))).any():
            raise ValueError(
                f"BCLoss {self.tensor_keys.teacher_index!r} must lie in [0, {len(self.teacher_actors)}), "
                f"got values {index.unique().tolist()}"
            )
        state = tensordict.get(self.tensor_keys.state)
        state = state[..., : state.shape[-1] - 2 if self.teacher_state_dim is None else self.teacher_state_dim]
        occupancy = tensordict.get(self.tensor_keys.occupancy)[..., : self.teacher_map_channels, :, :]
        actions = torch.empty_like(like)
        with torch.no_grad():
            for teacher_id, teacher in enumerate(self.teacher_actors):
                rows = index == teacher_id
                count = int(rows.sum())
                if count == 0:
                    continue
                view = TensorDict(
                    {self.tensor_keys.state: state[rows], self.tensor_keys.occupancy: occupancy[rows]},
                    batch_size=[count],
                )
                actions[rows] = teacher(view).get(self.tensor_keys.action)
        return actions

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Returns ``loss_bc`` (weighted) and ``bc_distance`` (the unweighted mean, detached)."""
        student_input = tensordict.select(*self.actor_network.in_keys)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            student_action = self.actor_network(student_input).get(self.tensor_keys.action)
        return self.from_student_action(tensordict, student_action)

    def from_student_action(self, tensordict: TensorDictBase, student_action: torch.Tensor) -> TensorDictBase:
        """``forward``'s result given the student actor's action on each row of ``tensordict``
        (:class:`amtc.learning.td3_losses.BoundTD3Losses` computes it without a parameter swap)."""
        if self.target == "trace":
            target_action = tensordict.get(self.tensor_keys.action)
        else:
            target_action = self._teacher_actions(tensordict, student_action)
        distance = (student_action - target_action).pow(2).sum(-1).mean()
        return TensorDict(loss_bc=self.weight * distance, bc_distance=distance.detach())
