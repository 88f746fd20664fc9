"""The agents' TD3 losses (amtc.learning.td3_losses) compute what TorchRL's TD3Loss and the BC
module compute on their own forward path (the oracle, tests/td3_oracle.py).

Two agents built from the same seed are given the same batches, one stepped by ``update``, the
other by the oracle: their losses, gradients and parameters must stay equal to the bit, step after
step, for every kind of update the trainer runs (teachers, the student with n-step rows, clipped
targets and trace or policy BC; state-only, cropped-map and whole-map networks).
"""

import dataclasses

import pytest
import torch
from td3_oracle import torchrl_update
from tensordict import TensorDict

from amtc.learning.networks import MAP_SIZE, NetworkSpec
from amtc.learning.td3 import TD3Hyperparameters, make_agent
from amtc.learning.td3_losses import BoundTD3Losses

LOW = torch.tensor([0.0, -0.6])
HIGH = torch.tensor([1.0, 0.6])
STATE_ONLY = NetworkSpec(conv_channels=(16, 32), kernels=(8, 4), strides=(4, 2), state_hidden=64, head=(64, 64),
                         car_frame=True, goal_bearing=True, egocentric=True, map_view="none")
CROP = dataclasses.replace(STATE_ONLY, egocentric=False, map_view="crop")
FULL = NetworkSpec(conv_channels=(4,), kernels=(8,), strides=(8,), state_hidden=8, head=(16,), map_pool=3)


def batch(size, state_dim, channels, seed, n_step=False, teachers=0, next_state=True, map_size=MAP_SIZE):
    generator = torch.Generator().manual_seed(seed)

    def maps():
        return (torch.rand(size, channels, map_size, map_size, generator=generator) < 0.2).to(torch.uint8)

    terminated = torch.rand(size, 1, generator=generator) < 0.2
    data = {"state": 3 * torch.randn(size, state_dim, generator=generator), "occupancy": maps(),
            "action": LOW + (HIGH - LOW) * torch.rand(size, 2, generator=generator)}
    if next_state:
        data.update({
            ("next", "state"): 3 * torch.randn(size, state_dim, generator=generator),
            ("next", "occupancy"): maps(),
            ("next", "reward"): 5 * (torch.rand(size, 1, generator=generator) < 0.3).float(),
            ("next", "done"): terminated, ("next", "terminated"): terminated.clone(),
            ("next", "truncated"): torch.zeros(size, 1, dtype=torch.bool),
        })
    if n_step:
        data["steps_to_next_obs"] = torch.randint(1, 11, (size, 1), generator=generator)
    if teachers:
        data["teacher_index"] = torch.randint(teachers, (size,), generator=generator)
    return TensorDict(data, batch_size=[size])


def pair(**kwargs):
    """The same agent twice, from the same seed: one for ``update``, one for the oracle."""
    agents = []
    for _ in range(2):
        torch.manual_seed(0)
        agents.append(make_agent(**kwargs))
    return agents


def run_both(agents, batches, bc_batches=None):
    """Each agent's losses and parameters after every update; both start from the same RNG state."""
    history = []
    for agent, step in zip(agents, (lambda agent, data, bc: agent.update(data, bc_batch=bc), torchrl_update)):
        torch.manual_seed(1)
        steps = []
        for i, data in enumerate(batches):
            bc = bc_batches[i] if bc_batches is not None and agent.needs_bc_batch else None
            losses = step(agent, data, bc)
            critic = agent.critic_optimizer.param_groups[0]["params"]
            grads = [None if p.grad is None else p.grad.clone() for p in critic]
            params = [t.detach().clone() for t in agent.loss.state_dict().values()]
            steps.append((losses, grads, params))
        history.append(steps)
    return history


def assert_identical(history):
    fast, reference = history
    for step, ((losses_a, grads_a, params_a), (losses_b, grads_b, params_b)) in enumerate(zip(fast, reference)):
        assert losses_a == losses_b, f"update {step}: losses differ"
        assert all(torch.equal(a, b) for a, b in zip(grads_a, grads_b)), f"update {step}: critic gradients differ"
        assert all(torch.equal(a, b) for a, b in zip(params_a, params_b)), f"update {step}: parameters differ"


@pytest.mark.parametrize("network", [STATE_ONLY, CROP, FULL], ids=["state-only", "crop", "full-map"])
def test_teacher_updates_are_identical(network):
    hyper = TD3Hyperparameters(target_range=(-5.0, 5.0))
    agents = pair(state_dim=7, map_channels=2, network=network, hyperparameters=hyper)
    batches = [batch(64, 7, 2, seed) for seed in range(6)]
    assert_identical(run_both(agents, batches))


@pytest.mark.parametrize("network", [STATE_ONLY, CROP], ids=["state-only", "crop"])
def test_student_updates_with_n_step_clipping_and_trace_bc_are_identical(network):
    hyper = TD3Hyperparameters(target_range=(0.0, 5.0), n_step=True)
    agents = pair(state_dim=9, map_channels=3, network=network, hyperparameters=hyper, bc_target="trace",
                  bc_weight=2.0)
    batches = [batch(64, 9, 3, seed, n_step=True) for seed in range(6)]
    traces = [batch(64, 9, 3, 100 + seed, next_state=False) for seed in range(6)]
    history = run_both(agents, batches, traces)
    assert_identical(history)
    assert "loss_bc" in history[0][1][0]


def test_student_updates_with_policy_bc_are_identical():
    torch.manual_seed(5)
    teachers = [make_agent(state_dim=7, map_channels=2, network=FULL).actor for _ in range(2)]
    agents = pair(state_dim=9, map_channels=3, network=FULL, bc_target="policy", bc_weight=1.0,
                  teacher_actors=teachers)
    batches = [batch(64, 9, 3, seed, teachers=2) for seed in range(4)]
    assert_identical(run_both(agents, batches))


def test_fast_path_reads_the_parameters_the_optimisers_and_target_updates_change():
    fast, _ = pair(state_dim=7, map_channels=2, network=STATE_ONLY)
    bound = fast.bound_losses
    optimised = fast.critic_optimizer.param_groups[0]["params"]
    assert all(any(tensor is p for p in optimised) for _, tensor in bound._critics)
    before = [tensor.clone() for _, tensor in bound._target_critics]
    fast.update(batch(32, 7, 2, 0))
    fast.update(batch(32, 7, 2, 1))
    assert all(not torch.equal(a, tensor) for a, (_, tensor) in zip(before, bound._target_critics))


def test_fast_path_refuses_networks_it_cannot_bind():
    agent = make_agent(state_dim=7, map_channels=2, network=STATE_ONLY)
    agent.loss.actor_network.module = torch.nn.Identity()
    with pytest.raises(TypeError, match="ConvActor"):
        BoundTD3Losses(agent.loss)
