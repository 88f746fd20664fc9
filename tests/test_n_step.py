"""td3.student_n_step: the student learns from n-step returns of its attempts and their hindsight
copies, each bootstrapped with its own discount."""

import dataclasses

import pytest
import torch

from amtc.envs.rules import reached
from amtc.experiment.builders import make_agents, make_buffers, make_n_step, make_relabeller
from amtc.experiment.train import store
from amtc.learning.hindsight import HindsightRelabeller
from amtc.learning.n_step import STEPS, NStep
from amtc.learning.td3 import TD3Hyperparameters, make_agent
from amtc.learning.trials import Trial, TrialRecord
from amtc.runs.config import load_config
from amtc.runs.sections import ConfigError
from tests.test_agents import TINY, transitions
from tests.test_hindsight import RADIUS, real_attempt

GAMMA = 0.99
FLAGS = [("next", "terminated"), ("next", "truncated"), ("next", "done")]
FIELDS = [("next", "state"), ("next", "occupancy"), ("next", "reward"), *FLAGS]


def succeeded(attempt):
    """``attempt`` as if its last step had reached the goal."""
    attempt = attempt.clone()
    attempt["next", "reward"][-1] = 5.0
    attempt["next", "terminated"][-1] = True
    attempt["next", "truncated"][-1] = False
    return attempt


def test_one_step_leaves_every_transition_as_it_was():
    attempt = succeeded(real_attempt(steps=20))
    torch.manual_seed(0)
    copies = HindsightRelabeller(2, RADIUS, 5.0, 0.0).relabel(attempt)
    one = NStep(1, GAMMA, RADIUS, 5.0, 0.0)
    for original, stepped in ((attempt, one.attempt(attempt)), (copies, one.copies(attempt, copies.clone()))):
        for key in FIELDS:
            assert torch.equal(stepped[key], original[key]), key
        assert torch.equal(stepped[STEPS], torch.ones_like(stepped[STEPS]))


@pytest.mark.parametrize("failure_reward", [0.0, -0.5])
def test_copies_hold_the_n_step_return_of_replaying_their_attempt_towards_their_goal(failure_reward):
    attempt = real_attempt(steps=30)
    torch.manual_seed(0)
    copies = HindsightRelabeller(3, RADIUS, 5.0, failure_reward).relabel(attempt)
    n = 6
    stepped = NStep(n, GAMMA, RADIUS, 5.0, failure_reward).copies(attempt, copies.clone())
    positions = attempt["next", "state"][:, :2].tolist()
    for i, goal in enumerate(copies["state"][:, 7:9].tolist()):
        t, total, m, success = i // 3, 0.0, 0, False
        for j in range(t, min(t + n, 30)):
            m += 1
            if reached(positions[j], goal, RADIUS)[0]:
                total += GAMMA ** (j - t) * 5.0
                success = True
                break
            total += GAMMA ** (j - t) * failure_reward
        assert stepped["next", "reward"][i].item() == pytest.approx(total, abs=1e-5)
        assert stepped[STEPS][i].item() == m
        assert bool(stepped["next", "terminated"][i]) == success
        assert torch.equal(stepped["next", "state"][i, :7], attempt["next", "state"][t + m - 1, :7])
        assert stepped["next", "state"][i, 7:9].tolist() == pytest.approx(goal)
        assert torch.equal(stepped["next", "occupancy"][i, :2], attempt["next", "occupancy"][t + m - 1, :2])
        assert torch.equal(stepped["next", "occupancy"][i, 2], copies["next", "occupancy"][i, 2])
    assert (stepped[STEPS] > 1).any() and stepped["next", "terminated"].any()


def test_an_attempt_carries_its_final_reward_back_n_steps_and_keeps_its_ending():
    n = 4
    won = NStep(n, GAMMA, RADIUS, 5.0, 0.0).attempt(succeeded(real_attempt(steps=10)))
    expected = [0.0] * 6 + [5.0 * GAMMA ** (9 - t) for t in range(6, 10)]
    assert won["next", "reward"].reshape(-1).tolist() == pytest.approx(expected)
    assert won["next", "terminated"].reshape(-1).tolist() == [False] * 6 + [True] * 4
    assert won[STEPS].reshape(-1).tolist() == [4] * 7 + [3, 2, 1]
    lost = NStep(n, GAMMA, RADIUS, 5.0, 0.0).attempt(real_attempt(steps=10))
    # a missed attempt that ran out of steps: the windows that reach its end bootstrap from its last state
    assert not lost["next", "terminated"].any()
    assert lost["next", "truncated"].reshape(-1).tolist() == [False] * 6 + [True] * 4
    assert all(torch.equal(lost["next", "state"][t], lost["next", "state"][9]) for t in range(6, 10))


def test_n_step_targets_bootstrap_with_gamma_to_each_transitions_own_steps():
    hyper = TD3Hyperparameters(gamma=0.9, policy_noise=0.0, target_range=(-1.0, 1.0))
    torch.manual_seed(0)
    plain = make_agent(state_dim=7, map_channels=2, network=TINY, hyperparameters=hyper)
    torch.manual_seed(0)
    n_step = make_agent(state_dim=7, map_channels=2, network=TINY,
                        hyperparameters=dataclasses.replace(hyper, n_step=True))
    batch = transitions(64, 7, 2, seed=11)
    batch[STEPS] = torch.ones(64, 1, dtype=torch.long)
    _, same = n_step.loss.value_loss(batch.clone())
    _, reference = plain.loss.value_loss(batch.clone())
    torch.testing.assert_close(same["target_value"], reference["target_value"])
    batch[STEPS] = torch.arange(64).remainder(10).add(1).unsqueeze(-1)
    _, metadata = n_step.loss.value_loss(batch.clone())
    next_value = metadata["next_state_value"]
    alive = (~batch["next", "terminated"]).float().reshape(-1)
    discount = 0.9 ** batch[STEPS].reshape(-1).double()
    expected = batch["next", "reward"].reshape(-1) + discount.float() * alive * next_value
    torch.testing.assert_close(metadata["target_value"], expected.clamp(-1.0, 1.0))
    with pytest.raises(KeyError, match="discount"):
        n_step.loss.value_loss(batch.exclude(STEPS))


def test_student_n_step_reaches_only_the_students_buffer_and_targets():
    config = load_config("smoke", ["her.goals=2", "td3.buffer_size=1000", "td3.student_n_step=3"])
    agents = make_agents(config, torch.device("cpu"))
    assert agents["student"].hyperparameters.n_step
    assert not agents["teacher_0"].hyperparameters.n_step
    assert make_n_step(load_config("smoke")) is None
    with pytest.raises(ConfigError, match="td3.student_n_step"):
        load_config("smoke", ["td3.student_n_step=0"])
    attempt = succeeded(real_attempt(steps=12))
    trial = Trial(None, attempt, None, TrialRecord(0, True, 5.0, -5.0, 3.0, 12, 0))
    buffers = make_buffers(config)
    torch.manual_seed(0)
    store(trial, buffers, make_relabeller(config), maps=True, n_step=make_n_step(config))
    stored = buffers["student"].storage.get(torch.arange(len(buffers["student"])))
    assert len(buffers["student"]) == 12 * 3
    assert stored["next", "reward"][:12].reshape(-1).tolist() == pytest.approx(
        [0.0] * 9 + [5.0 * GAMMA ** 2, 5.0 * GAMMA, 5.0])
    assert torch.equal(stored["next", "state"][0], attempt["next", "state"][2])
