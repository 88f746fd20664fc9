"""TD3's losses as every agent computes them: TorchRL's ``TD3Loss`` on parameters bound once, its
clipped TD(0) / n-step target, and the soft update of the targets.

``TD3Loss`` keeps each network's parameters in a ``TensorDictParams`` and swaps them into the
module (``to_module``) on every forward: the target actor, the twin critics one after the other,
the target critics, the actor. With this project's small networks that bookkeeping cost more
than the arithmetic (``benchmarks/speed/update_speed.py``). :class:`BoundTD3Losses` computes the same
losses from the same tensors, the loss module's own parameters, targets and value estimator:

- each network runs in its functional form (:func:`amtc.learning.networks.run_layers`) on the
  loss's parameter tensors, the twin critics on the two slices of the stacked parameters, so
  gradients reach the same leaves the optimisers hold;
- the inputs every network of the agent reads (car-frame features, cropped or pooled maps) are
  computed once per batch rather than once per network (:meth:`MapStateEncoder.prepare`);
- the operations are TD3Loss's, in its order: the same noise draw, the same clamps, TD3Loss's own
  value estimator for the target, the same reductions.

So the losses, gradients and every later parameter are the same as ``TD3Loss.value_loss`` /
``actor_loss`` give, to the bit: ``tests/test_td3_losses.py`` holds them to TorchRL's own forward
path (``tests/td3_oracle.py``), the oracle; the action of the second critic, which TD3Loss also
computes in the actor loss but does not use, is skipped.

:class:`ClippedTD0Estimator` is the value estimator ``TD3Loss`` owns: TorchRL's TD(0) target,
clipped to the return range, bootstrapping n-step rows with ``gamma^m``.
:class:`ForeachSoftUpdate` is TorchRL's ``SoftUpdate`` with its lerp done by one foreach call.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from tensordict import TensorDictBase
from torchrl.objectives import SoftUpdate, TD3Loss
from torchrl.objectives.utils import distance_loss
from torchrl.objectives.value import TD0Estimator

from amtc.learning.bc_loss import BCLoss
from amtc.learning.networks import ConvActor, ConvCritic, EncoderInputs


class ClippedTD0Estimator(TD0Estimator):
    """TorchRL's TD(0) target, clipped to ``[low, high]``; with ``n_step``, a batch must say how many
    steps each transition spans (``steps_to_next_obs``), which TD(0) turns into ``gamma^m``.

    With sparse rewards the returns are bounded (:func:`amtc.envs.rules.return_range`), but a
    critic extrapolates past the bounds where it has seen few successes (the student's goals
    behind the car, where a trained critic was measured at -1.35 to -0.26 with returns in
    [0, 5]); bootstrapping then carries the error on. Andrychowicz et al. (2017) clip the targets
    of hindsight DDPG to the return range for this.
    """

    def __init__(self, *, low: float = -math.inf, high: float = math.inf, n_step: bool = False, **kwargs):
        super().__init__(**kwargs)
        self.low, self.high = float(low), float(high)
        self.n_step = n_step

    def value_estimate(self, tensordict, *args, **kwargs) -> torch.Tensor:
        steps = self.tensor_keys.steps_to_next_obs
        if self.n_step and tensordict.get(steps, None) is None:
            raise KeyError(f"the batch has no {steps!r}: n-step transitions bootstrap with their own "
                           "discount gamma^m, and without m it would be gamma")
        return super().value_estimate(tensordict, *args, **kwargs).clamp(self.low, self.high)


class PreparedBatch(NamedTuple):
    """The networks' inputs for a batch's states and next states (None for batches without)."""

    inputs: EncoderInputs
    next_inputs: EncoderInputs | None


def _leaves(params: TensorDictBase, keep=None) -> list[tuple[str, torch.Tensor]]:
    """``(name, tensor)`` of every leaf, named as the wrapped module names it (the TensorDict
    module's leading ``module`` dropped)."""
    leaves = []
    for key, tensor in params.items(include_nested=True, leaves_only=True):
        key = (key,) if isinstance(key, str) else key
        name = ".".join(key[1:] if key[0] == "module" else key)
        if keep is None or name in keep:
            leaves.append((name, tensor))
    return leaves


class BoundTD3Losses:
    """``value_loss`` and ``actor_loss`` of a ``TD3Loss`` over :class:`ConvActor` /
    :class:`ConvCritic` networks (and the BC term of a :class:`BCLoss`), computed as TD3Loss
    computes them, on its own parameter tensors, without parameter swaps."""

    def __init__(self, loss: TD3Loss, bc_loss: BCLoss | None = None):
        actor, critic = loss.actor_network.module, loss.qvalue_network.module
        if not (isinstance(actor, ConvActor) and isinstance(critic, ConvCritic)):
            raise TypeError("BoundTD3Losses runs ConvActor and ConvCritic networks, got "
                            f"{type(actor).__name__} and {type(critic).__name__}")
        if actor.encoder.input_spec() != critic.encoder.input_spec():
            raise ValueError("the actor and the critic must read the same inputs to share them")
        if loss.reduction != "mean":
            raise ValueError(f"BoundTD3Losses reduces as TD3Loss's 'mean', got reduction={loss.reduction!r}")
        self.loss, self.bc_loss = loss, bc_loss
        self.actor, self.critic = actor, critic
        actor_parameters = {name for name, _ in actor.named_parameters()}
        self._target_actor = dict(_leaves(loss.target_actor_network_params, keep=actor_parameters))
        self._critics = _leaves(loss.qvalue_network_params)
        self._target_critics = _leaves(loss.target_qvalue_network_params)
        self.num_critics = loss.num_qvalue_nets

    def _split(self, leaves: list[tuple[str, torch.Tensor]], detach: bool = False) -> list[dict[str, torch.Tensor]]:
        """The stacked critic parameters as one ``{name: tensor}`` per critic (slices of the
        stacked leaves, so gradients reach them)."""
        per_critic = [{} for _ in range(self.num_critics)]
        for name, tensor in leaves:
            for params, piece in zip(per_critic, (tensor.detach() if detach else tensor).unbind(0)):
                params[name] = piece
        return per_critic

    def prepare(self, batch: TensorDictBase, next_state: bool = True) -> PreparedBatch:
        """The inputs of every network on ``batch``, once (``next_state`` also for its next states)."""
        prepare = self.actor.encoder.prepare
        inputs = prepare(batch.get("state"), batch.get("occupancy"))
        next_inputs = prepare(batch.get(("next", "state")), batch.get(("next", "occupancy"))) if next_state else None
        return PreparedBatch(inputs, next_inputs)

    def value_loss(self, batch: TensorDictBase, prepared: PreparedBatch) -> torch.Tensor:
        """``TD3Loss.value_loss(batch)[0]``: the twin critics' squared TD errors towards the
        clipped double-Q target with target policy smoothing, summed over critics, averaged."""
        loss = self.loss
        action = batch.get(loss.tensor_keys.action)
        noise = (torch.randn_like(action) * loss.policy_noise).clamp(-loss.noise_clip, loss.noise_clip)
        with torch.no_grad():
            next_action = (self.actor.act(prepared.next_inputs, self._target_actor) + noise).clamp(
                loss.min_action, loss.max_action)
            next_q = torch.stack([self.critic.value(prepared.next_inputs, next_action, params)
                                  for params in self._split(self._target_critics)]).squeeze(-1)
        next_value = next_q.min(0)[0]
        current = torch.stack([self.critic.value(prepared.inputs, action, params)
                               for params in self._split(self._critics)]).squeeze(-1)
        target = loss.value_estimator.value_estimate(batch, next_value=next_value.unsqueeze(-1)).squeeze(-1)
        return distance_loss(current, target.expand_as(current), loss_function=loss.loss_function).sum(0).mean()

    def actor_loss(self, prepared: PreparedBatch) -> torch.Tensor:
        """``TD3Loss.actor_loss(batch)[0]``: minus the first critic's value of the actor's action
        (the critics' parameters detached, so only the actor learns from it)."""
        action = self.actor.act(prepared.inputs)
        first_critic = self._split(self._critics, detach=True)[0]
        return (-self.critic.value(prepared.inputs, action, first_critic).squeeze(-1)).mean()

    def bc(self, bc_data: TensorDictBase) -> TensorDictBase:
        """``bc_loss(bc_data)``: the student actor's action on each row, cloned towards its target."""
        action = self.actor.act(self.prepare(bc_data, next_state=False).inputs)
        return self.bc_loss.from_student_action(bc_data, action)


class ForeachSoftUpdate(SoftUpdate):
    """TorchRL's ``SoftUpdate`` (``target.lerp_(source, 1 - eps)`` for every parameter), as one
    ``torch._foreach_lerp_`` over all of them: the same kernel per tensor, one call in all."""

    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError(f"{type(self).__name__} must be initialized (init_()) before step()")
        if getattr(self, "_pairs", None) is None:
            targets, sources = [], []
            for key, source_params in self._sources.items():
                target_params = self._targets.get(f"target_{key}")
                for name, source in source_params.items(include_nested=True, leaves_only=True):
                    target = target_params.get(name)
                    if target.requires_grad:
                        raise RuntimeError("the target parameter is part of a graph.")
                    targets.append(target.data)
                    sources.append(source.data)
            self._pairs = (targets, sources)
        torch._foreach_lerp_(*self._pairs, 1 - self.eps)
