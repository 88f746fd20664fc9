import copy
import dataclasses

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule

from amtc.envs.rules import return_range
from amtc.learning.bc_loss import BCLoss
from amtc.learning.networks import MAP_SIZE, NetworkSpec, make_actor, make_critic
from amtc.learning.td3 import TD3Agent, TD3Hyperparameters, make_agent

TINY = NetworkSpec(conv_channels=(4,), kernels=(8,), strides=(8,), state_hidden=8, head=(16,))
LOW = torch.tensor([0.0, -0.6])
HIGH = torch.tensor([1.0, 0.6])


def transitions(batch_size, state_dim, channels, seed, teachers=0):
    generator = torch.Generator().manual_seed(seed)

    def maps():
        return (torch.rand(batch_size, channels, MAP_SIZE, MAP_SIZE, generator=generator) < 0.2).to(torch.uint8)

    terminated = torch.rand(batch_size, 1, generator=generator) < 0.2
    data = {
        "state": torch.randn(batch_size, state_dim, generator=generator),
        "occupancy": maps(),
        "action": LOW + (HIGH - LOW) * torch.rand(batch_size, 2, generator=generator),
        ("next", "state"): torch.randn(batch_size, state_dim, generator=generator),
        ("next", "occupancy"): maps(),
        ("next", "reward"): torch.randn(batch_size, 1, generator=generator),
        ("next", "done"): terminated,
        ("next", "terminated"): terminated.clone(),
        ("next", "truncated"): torch.zeros(batch_size, 1, dtype=torch.bool),
    }
    if teachers:
        data["teacher_index"] = torch.randint(teachers, (batch_size,), generator=generator)
    return TensorDict(data, batch_size=[batch_size])


def teacher_agent(seed=0):
    torch.manual_seed(seed)
    return make_agent(state_dim=7, map_channels=2, network=TINY)


def snapshot(params):
    return [p.detach().clone() for p in params.values(True, True)]


def changed(before, params):
    return any(not torch.equal(a, b) for a, b in zip(before, params.values(True, True)))


def all_params(agent):
    return [p.detach().clone() for p in agent.loss.state_dict().values()]


def test_critic_moves_every_update_and_actor_every_second():
    agent = teacher_agent()
    batch = transitions(16, 7, 2, seed=1)
    for call in range(1, 5):
        actor_before = snapshot(agent.loss.actor_network_params)
        critic_before = snapshot(agent.loss.qvalue_network_params)
        losses = agent.update(batch)
        assert changed(critic_before, agent.loss.qvalue_network_params)
        assert changed(actor_before, agent.loss.actor_network_params) == (call % 2 == 0)
        assert ("loss_actor" in losses) == (call % 2 == 0)
        assert isinstance(losses["loss_qvalue"], float)
    assert agent.num_updates == 4


def test_each_td3_loss_only_reaches_its_own_network():
    agent = teacher_agent()
    batch = transitions(16, 7, 2, seed=2)
    actor_params = list(agent.actor.parameters())
    critic_params = [p for p in agent.loss.qvalue_network_params.values(True, True) if p.requires_grad]

    loss_qvalue, _ = agent.loss.value_loss(batch)
    loss_qvalue.backward()
    assert all(p.grad is None or not p.grad.any() for p in actor_params)
    assert all(p.grad is not None for p in critic_params) and any(p.grad.any() for p in critic_params)

    for p in actor_params + critic_params:
        p.grad = None
    loss_actor, _ = agent.loss.actor_loss(batch)
    loss_actor.backward()
    assert all(p.grad is None or not p.grad.any() for p in critic_params)
    assert all(p.grad is not None for p in actor_params) and any(p.grad.any() for p in actor_params)


def test_targets_follow_the_soft_update_on_actor_steps_only():
    tau = 0.1
    torch.manual_seed(0)
    agent = make_agent(state_dim=7, map_channels=2, network=TINY, hyperparameters=TD3Hyperparameters(tau=tau))
    batch = transitions(16, 7, 2, seed=3)
    pairs = [
        (agent.loss.actor_network_params, agent.loss.target_actor_network_params),
        (agent.loss.qvalue_network_params, agent.loss.target_qvalue_network_params),
    ]
    targets_before = [snapshot(target) for _, target in pairs]
    agent.update(batch)  # critic step only
    for before, (_, target) in zip(targets_before, pairs):
        assert not changed(before, target)
    agent.update(batch)  # critic and actor step, then the soft update
    for before, (source, target) in zip(targets_before, pairs):
        for old, new_source, new_target in zip(before, source.values(True, True), target.values(True, True)):
            torch.testing.assert_close(new_target, old + tau * (new_source.detach() - old))
        assert changed(before, target)


def test_exploration_actions_are_clipped_into_the_box():
    torch.manual_seed(0)
    agent = make_agent(
        state_dim=9, map_channels=3, network=TINY, hyperparameters=TD3Hyperparameters(exploration_sigma=1.0)
    )
    observation = transitions(256, 9, 3, seed=4).select("state", "occupancy")
    with torch.no_grad():
        deterministic = agent.actor(observation.clone())["action"]
        noisy = agent.exploration_policy(observation.clone())["action"]
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            evaluated = agent.exploration_policy(observation.clone())["action"]
    assert (noisy >= LOW).all() and (noisy <= HIGH).all()
    assert (noisy == LOW).any() and (noisy == HIGH).any()  # sigma 1 pushes many actions past the edges
    assert not torch.equal(noisy, deterministic)
    assert torch.equal(evaluated, deterministic)


def test_same_seed_gives_identical_parameters_after_updates():
    results = []
    for _ in range(2):
        agent = teacher_agent(seed=5)
        torch.manual_seed(6)
        for step in range(4):
            agent.update(transitions(16, 7, 2, seed=step))
        results.append(all_params(agent))
    assert all(torch.equal(a, b) for a, b in zip(*results))


def test_state_dict_round_trip_resumes_identically():
    agent = teacher_agent(seed=0)
    for step in range(3):
        agent.update(transitions(16, 7, 2, seed=step))
    saved = copy.deepcopy(agent.state_dict())
    rng = torch.get_rng_state()
    for step in range(3, 6):
        agent.update(transitions(16, 7, 2, seed=step))
    expected = all_params(agent)

    resumed = teacher_agent(seed=99)
    resumed.load_state_dict(saved)
    assert resumed.num_updates == 3 and resumed.next_update_trains_actor is True
    torch.set_rng_state(rng)
    for step in range(3, 6):
        resumed.update(transitions(16, 7, 2, seed=step))
    assert all(torch.equal(a, b) for a, b in zip(expected, all_params(resumed)))
    assert all(torch.equal(a, b) for a, b in zip(agent.actor.parameters(), resumed.actor.parameters()))


def test_load_state_dict_names_missing_parts():
    agent = teacher_agent()
    state = agent.state_dict()
    del state["critic_optimizer"]
    with pytest.raises(ValueError, match="critic_optimizer"):
        agent.load_state_dict(state)


def test_student_policy_bc_enters_the_actor_step_and_leaves_teachers_alone():
    teachers = [teacher_agent(seed=s) for s in (1, 2)]
    batch = transitions(16, 9, 3, seed=7, teachers=2)
    actors_after = {}
    for weight in (0.0, 100.0):
        torch.manual_seed(3)
        student = make_agent(
            state_dim=9, map_channels=3, network=TINY, bc_target="policy", bc_weight=weight,
            teacher_actors=[t.actor for t in teachers],
        )
        teacher_before = [copy.deepcopy(t.loss.state_dict()) for t in teachers]
        torch.manual_seed(4)
        assert "loss_bc" not in student.update(batch)
        losses = student.update(batch)
        assert ("loss_bc" in losses) == (weight > 0)
        actors_after[weight] = [p.detach().clone() for p in student.actor.parameters()]
        for teacher, before in zip(teachers, teacher_before):
            assert all(torch.equal(before[k], v) for k, v in teacher.loss.state_dict().items())
            assert all(p.grad is None for p in teacher.actor.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(actors_after[0.0], actors_after[100.0]))


def test_trace_bc_asks_for_a_bc_batch_on_actor_steps():
    torch.manual_seed(0)
    student = make_agent(state_dim=9, map_channels=3, network=TINY, bc_target="trace", bc_weight=1.0)
    batch = transitions(16, 9, 3, seed=8)
    trace = transitions(8, 9, 3, seed=9).select("state", "occupancy", "action")
    assert not student.needs_bc_batch
    student.update(batch)
    assert student.needs_bc_batch
    with pytest.raises(ValueError, match="bc_batch"):
        student.update(batch)
    losses = student.update(batch, trace)
    assert losses["loss_bc"] > 0 and "loss_actor" in losses


def test_bc_batch_without_trace_bc_raises():
    agent = teacher_agent()
    with pytest.raises(ValueError, match="bc_batch"):
        agent.update(transitions(16, 7, 2, seed=0), transitions(8, 7, 2, seed=1))


def test_bc_loss_must_be_over_the_agents_actor():
    actor = make_actor(state_dim=9, map_channels=3, network=TINY)
    other = make_actor(state_dim=9, map_channels=3, network=TINY)
    with pytest.raises(ValueError, match="bc_loss"):
        TD3Agent(
            actor=actor,
            critic=make_critic(state_dim=9, map_channels=3, network=TINY),
            bc_loss=BCLoss(other, target="trace", weight=1.0),
        )


def test_bad_hyperparameters_raise():
    with pytest.raises(ValueError, match="policy_delay"):
        TD3Hyperparameters(policy_delay=0)
    with pytest.raises(ValueError, match="tau"):
        TD3Hyperparameters(tau=0.0)


def test_critic_target_is_the_clipped_double_q_td0_target():
    torch.manual_seed(0)
    gamma = 0.9
    agent = make_agent(
        state_dim=7, map_channels=2, network=TINY, hyperparameters=TD3Hyperparameters(gamma=gamma, policy_noise=0.0)
    )
    batch = transitions(16, 7, 2, seed=10)
    _, metadata = agent.loss.value_loss(batch)
    loss = agent.loss
    next_td = batch["next"].select("state", "occupancy").clone()
    with torch.no_grad():
        with loss.target_actor_network_params.to_module(loss.actor_network):
            next_td = loss.actor_network(next_td)
        next_q = []
        for i in range(2):
            with loss.target_qvalue_network_params[i].to_module(loss.qvalue_network):
                next_q.append(loss.qvalue_network(next_td.clone())["state_action_value"])
    not_terminated = (~batch["next", "terminated"]).float()
    expected = batch["next", "reward"] + gamma * not_terminated * torch.minimum(*next_q)
    torch.testing.assert_close(metadata["target_value"], expected.squeeze(-1))


def test_correlated_exploration_is_an_ou_process_with_the_asked_correlation_and_std():
    rho, std = 0.9, 0.05
    torch.manual_seed(0)
    agent = make_agent(state_dim=7, map_channels=2, network=TINY,
                       hyperparameters=TD3Hyperparameters(exploration_sigma=std, exploration_correlation=rho))
    assert isinstance(agent.exploration_module, OrnsteinUhlenbeckProcessModule)
    # A batch of independent rows, stepped 200 turns, the policy's memory handed back each turn.
    rows = 512
    td = transitions(rows, 7, 2, seed=1).select("state", "occupancy")
    td["is_init"] = torch.ones(rows, 1, dtype=torch.bool)
    with torch.no_grad():
        mean = agent.actor(td.clone())["action"]
        noise = []
        for _ in range(200):
            td = agent.exploration_policy(td)
            noise.append(td["action"] - mean)
            td["is_init"] = torch.zeros(rows, 1, dtype=torch.bool)
    noise = torch.stack(noise)[100:]  # stationary part
    inside = (mean > LOW + 0.3) & (mean < HIGH - 0.3)  # rows the box clipping does not touch
    first, second = noise[:-1][:, inside.all(-1)], noise[1:][:, inside.all(-1)]
    correlation = ((first * second).mean() / (first * first).mean()).item()
    assert abs(correlation - rho) < 0.03
    assert abs(first.std().item() - std) < 0.1 * std


def test_correlated_exploration_restarts_on_is_init_and_stays_in_the_box():
    torch.manual_seed(0)
    agent = make_agent(state_dim=7, map_channels=2, network=TINY,
                       hyperparameters=TD3Hyperparameters(exploration_sigma=2.0, exploration_correlation=0.95))
    td = transitions(64, 7, 2, seed=2).select("state", "occupancy")
    td["is_init"] = torch.zeros(64, 1, dtype=torch.bool)
    with torch.no_grad():
        for _ in range(20):
            td = agent.exploration_policy(td)
            assert ((td["action"] >= LOW) & (td["action"] <= HIGH)).all()
        carried = td["_ou_prev_noise"].abs().mean()
        td["is_init"] = torch.ones(64, 1, dtype=torch.bool)
        td = agent.exploration_policy(td)
    # After a restart the noise is one step's worth: std * sqrt(1 - rho^2), far below what ran on.
    assert td["_ou_prev_noise"].abs().mean() < 0.5 * carried
    assert (td["_ou_steps"] == 1).all()


def test_zero_correlation_keeps_the_papers_iid_gaussian_module():
    agent = make_agent(state_dim=7, map_channels=2, network=TINY)
    assert isinstance(agent.exploration_module, AdditiveGaussianModule)
    with pytest.raises(ValueError, match="exploration_correlation"):
        TD3Hyperparameters(exploration_correlation=1.0)


def test_clipped_targets_are_the_td0_targets_clamped_to_the_return_range():
    torch.manual_seed(0)
    hyper = TD3Hyperparameters(gamma=0.9, policy_noise=0.0)
    plain = make_agent(state_dim=7, map_channels=2, network=TINY, hyperparameters=hyper)
    torch.manual_seed(0)
    clipped = make_agent(state_dim=7, map_channels=2, network=TINY,
                         hyperparameters=dataclasses.replace(hyper, target_range=(-0.5, 0.5)))
    batch = transitions(64, 7, 2, seed=11)
    batch["next", "reward"] *= 3
    _, unclipped = plain.loss.value_loss(batch.clone())
    _, metadata = clipped.loss.value_loss(batch.clone())
    target = unclipped["target_value"]
    assert (target < -0.5).any() and (target > 0.5).any()
    torch.testing.assert_close(metadata["target_value"], target.clamp(-0.5, 0.5))
    assert set(clipped.state_dict()["loss"]) == set(plain.state_dict()["loss"])


def test_return_range_bounds_sparse_and_per_step_rewards():
    assert return_range((5.0, 0.0)) == (0.0, 5.0)
    assert return_range((-5.0, 5.0)) == (-5.0, 5.0)
    low, high = return_range((5.0, -1.0), every_step=(-1.0,), gamma=0.9)
    assert high == 5.0 and low == pytest.approx(-10.0)
    with pytest.raises(ValueError, match="target_range"):
        TD3Hyperparameters(target_range=(1.0, -1.0))


def test_clip_targets_gives_each_critic_the_range_of_its_own_rewards():
    from amtc.experiment.builders import make_agents
    from amtc.runs.config import load_config
    from amtc.runs.sections import ConfigError

    agents = make_agents(load_config("default"), torch.device("cpu"))
    assert agents["student"].hyperparameters.target_range == (0.0, 5.0)
    assert agents["teacher_0"].hyperparameters.target_range == (-5.0, 5.0)
    plain = make_agents(load_config("default", ["td3.clip_targets=false"]), torch.device("cpu"))
    assert all(agent.hyperparameters.target_range is None for agent in plain.values())
    with pytest.raises(ConfigError, match="td3.clip_targets"):
        load_config("default", ["td3.clip_targets=1"])
