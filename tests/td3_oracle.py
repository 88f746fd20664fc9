"""TorchRL's own TD3 forward path: the oracle the package's bound losses are held to.

:func:`torchrl_update` is :meth:`amtc.learning.td3.TD3Agent.update` with the losses computed by
``TD3Loss.value_loss`` / ``actor_loss`` and the ``BCLoss`` module themselves (their per-forward
parameter swaps included), on the agent's own loss module, optimisers and target updater. An
agent stepped with it and its twin stepped with ``update`` must stay equal to the bit
(``tests/test_td3_losses.py``).
"""

from tensordict import TensorDictBase

from amtc.learning.td3 import TD3Agent


def torchrl_update(agent: TD3Agent, batch: TensorDictBase, bc_batch: TensorDictBase | None = None
                   ) -> dict[str, float]:
    """One gradient step of ``agent`` as ``update`` takes it, through TorchRL's forward path."""
    agent.check_bc_batch(bc_batch)
    actor_step = agent.next_update_trains_actor
    agent.num_updates += 1
    loss_qvalue, _ = agent.loss.value_loss(batch)
    agent.critic_optimizer.zero_grad(set_to_none=True)
    loss_qvalue.backward()
    agent.critic_optimizer.step()
    losses = {"loss_qvalue": loss_qvalue.item()}
    if not actor_step:
        return losses
    loss_actor, _ = agent.loss.actor_loss(batch)
    total = loss_actor
    if agent.bc_loss is not None and agent.bc_loss.weight > 0:
        bc = agent.bc_loss(agent.bc_data(batch, bc_batch))
        total = total + bc["loss_bc"]
        losses["loss_bc"] = bc["loss_bc"].item()
        losses["bc_distance"] = bc["bc_distance"].item()
    agent.actor_optimizer.zero_grad(set_to_none=True)
    total.backward()
    agent.actor_optimizer.step()
    agent.target_updater.step()
    losses["loss_actor"] = loss_actor.item()
    return losses
