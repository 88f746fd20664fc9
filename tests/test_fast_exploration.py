"""FastExploration acts as TorchRL's TensorDictSequential(actor, noise module) does, to the bit."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from amtc.learning.fast_exploration import FastExploration
from amtc.learning.networks import NetworkSpec
from amtc.learning.td3 import TD3Hyperparameters, make_agent

NETWORK = NetworkSpec(conv_channels=(4,), kernels=(8,), strides=(8,), state_hidden=16, head=(32,), car_frame=True,
                      goal_bearing=True, map_view="crop")


def turns(count, rows, seed):
    generator = torch.Generator().manual_seed(seed)
    for turn in range(count):
        yield (3 * torch.randn(rows, 9, generator=generator),
               (torch.rand(rows, 3, 75, 75, generator=generator) < 0.1).to(torch.uint8),
               torch.rand(rows, 1, generator=generator) < (1.0 if turn == 0 else 0.2))


@pytest.mark.parametrize("correlation", [0.0, 0.9], ids=["gaussian", "ornstein-uhlenbeck"])
def test_actions_and_memory_match_the_torchrl_policy(correlation):
    torch.manual_seed(0)
    agent = make_agent(state_dim=9, map_channels=3, network=NETWORK,
                       hyperparameters=TD3Hyperparameters(exploration_sigma=0.5, exploration_correlation=correlation))
    assert isinstance(agent.collection_policy, FastExploration)
    actions = {}
    for name in ("torchrl", "fast"):
        torch.manual_seed(1)
        memory, taken = {}, []
        for state, occupancy, is_init in turns(6, 5, seed=2):
            if name == "fast":
                action, memory = agent.collection_policy.act_tensors(state, occupancy, is_init, memory)
            else:
                out = agent.exploration_policy(TensorDict({"state": state, "occupancy": occupancy, "is_init": is_init,
                                                           **memory}, batch_size=[5]))
                action = out["action"]
                memory = {key: out[key] for key in out.keys() if key.startswith("_ou")}
            taken.append((action, {key: value.clone() for key, value in memory.items()}))
        actions[name] = taken
    for (a, memory_a), (b, memory_b) in zip(actions["fast"], actions["torchrl"]):
        assert torch.equal(a, b)
        assert memory_a.keys() == memory_b.keys() and all(torch.equal(memory_a[k], memory_b[k]) for k in memory_a)
    low, high = agent.action_spec.space.low, agent.action_spec.space.high
    assert all(((a >= low) & (a <= high)).all() for a, _ in actions["fast"])


def test_deterministic_exploration_type_gives_the_actor_alone():
    torch.manual_seed(0)
    agent = make_agent(state_dim=9, map_channels=3, network=NETWORK,
                       hyperparameters=TD3Hyperparameters(exploration_sigma=0.5, exploration_correlation=0.9))
    state, occupancy, is_init = next(turns(1, 4, seed=3))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        action, memory = agent.collection_policy.act_tensors(state, occupancy, is_init, {})
    assert torch.equal(action, agent.actor.module(state, occupancy)) and memory == {}
