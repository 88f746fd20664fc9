"""TorchRL's own TD3 forward path: the oracle the package's bound losses are held to.

:func:`torchrl_update` is :meth:`amtc.learning.td3.TD3Agent.update` with the losses computed by
``TD3Loss.value_loss`` / ``actor_loss`` and the ``BCLoss`` module themselves (their per-forward
parameter swaps included), through the agent's own step (:meth:`TD3Agent.gradient_step`: its
optimisers and target updater). An agent stepped with it and its twin stepped with ``update``
must stay equal to the bit (``tests/test_td3_losses.py``).
"""

from tensordict import TensorDictBase

from amtc.learning.td3 import TD3Agent


def torchrl_update(agent: TD3Agent, batch: TensorDictBase, bc_batch: TensorDictBase | None = None
                   ) -> dict[str, float]:
    """One gradient step of ``agent`` as ``update`` takes it, the losses from TorchRL's forward path."""
    agent.check_bc_batch(bc_batch)
    return agent.gradient_step(batch, bc_batch, critic_loss=lambda: agent.loss.value_loss(batch)[0],
                               actor_loss=lambda: agent.loss.actor_loss(batch)[0], bc_loss=agent.bc_loss)
