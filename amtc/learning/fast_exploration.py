"""An agent's exploration policy on plain tensors: what ``TensorDictSequential(actor, noise)`` gives.

During collection every game's acting agent is one row of a few-row batch, and TorchRL's
exploration modules spend most of each call in TensorDict bookkeeping (building, validating and
projecting entries) rather than in the actor or the noise. :class:`FastExploration` computes the
same action from the same tensors: the actor's own forward, then the noise module's arithmetic in
its order (TorchRL's ``AdditiveGaussianModule._add_noise``, or the Ornstein-Uhlenbeck step of
``OrnsteinUhlenbeckProcessModule``), then the projection onto the box. The numbers, and the
draws from the torch RNG, are the same as the TorchRL policy's to the bit
(``tests/test_fast_exploration.py``).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import expand_as_right, expand_right
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule

from amtc.learning.networks import ConvActor


class FastExploration:
    """``act_tensors(state, occupancy, is_init, memory)``: the exploration action of an actor with
    TorchRL's Gaussian or Ornstein-Uhlenbeck noise module, and the noise's memory for the rows.

    ``memory`` holds what the Ornstein-Uhlenbeck module keeps between turns (its previous noise and
    step count, under the module's own keys), empty on a group's first call; the Gaussian module
    keeps nothing. Without exploration (``ExplorationType.DETERMINISTIC``) the noise is skipped, as
    the modules skip it.
    """

    def __init__(self, actor: TensorDictModule, noise: TensorDictModuleBase, action_spec: Bounded):
        if not isinstance(actor.module, ConvActor):
            raise TypeError(f"FastExploration runs a ConvActor, got {type(actor.module).__name__}")
        if not isinstance(noise, (AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule)):
            raise TypeError(f"FastExploration adds AdditiveGaussianModule or OrnsteinUhlenbeckProcessModule "
                            f"noise, got {type(noise).__name__}")
        self.actor = actor.module
        self.noise = noise
        self.low, self.high = action_spec.space.low, action_spec.space.high

    def act_tensors(self, state: torch.Tensor, occupancy: torch.Tensor, is_init: torch.Tensor | None,
                    memory: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        action = self.actor(state, occupancy)
        if exploration_type() not in (ExplorationType.RANDOM, None):
            return action, {}
        if isinstance(self.noise, AdditiveGaussianModule):
            return self.noise._add_noise(action), {}
        return self._ornstein_uhlenbeck(action, is_init, memory)

    def _ornstein_uhlenbeck(self, action: torch.Tensor, is_init: torch.Tensor | None,
                            memory: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """``OrnsteinUhlenbeckProcessModule``'s step (``_OrnsteinUhlenbeckProcess.add_sample``, then
        the projection its forward hook applies), on the action's rows."""
        ou = self.noise.ou
        rows = action.shape[:-1]
        if is_init is not None:
            if is_init.ndim > 1 and is_init.shape[-1] == 1:
                is_init = is_init.squeeze(-1)
            is_init = expand_right(is_init, rows)
        if ou.steps_key in memory:
            previous, steps = memory[ou.noise_key].clone(), memory[ou.steps_key].clone()
        else:
            previous = torch.zeros(action.shape, device=action.device)
            steps = torch.zeros(rows, dtype=torch.long, device=action.device)
        if is_init is not None:
            previous = torch.masked_fill(previous, expand_right(is_init, previous.shape), 0)
            steps = torch.masked_fill(steps, expand_right(is_init, steps.shape), 0)
        previous = previous + ou.x0
        noise = (previous + ou.theta * (ou.mu - previous) * ou.dt
                 + ou.current_sigma(expand_as_right(steps, previous)) * np.sqrt(ou.dt) * torch.randn_like(previous))
        action = torch.clamp(action + self.noise.eps * noise, self.low.expand_as(action), self.high.expand_as(action))
        return action, {ou.noise_key: noise - ou.x0, ou.steps_key: steps + 1}
