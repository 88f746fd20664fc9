"""The game under other MARL libraries, and the shared observation formats that make it fit.

The snippets of docs/interop.md are run here as they stand (read out of the page), so the page
cannot go stale; each run's rewards are then checked against the raw game replaying the same
seed and actions.
"""

import re
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces
from pettingzoo.test import api_test, seed_test

from amtc import teacher_student_v0
from amtc.envs.shared_observations import OBSERVATION_FORMATS, shared_flat_space, shared_space

PAGE = Path(__file__).resolve().parents[1] / "docs" / "interop.md"
SNIPPET = re.compile(r"<!-- snippet: (\w+) -->\n```python\n(.*?)```", re.DOTALL)
SNIPPET_GAME = dict(n_teachers=2, goals_per_teacher=1, teacher_steps=40, student_steps=20)
SMALL = dict(teacher_steps=6, student_steps=9)
MAP_VALUES = 3 * 75 * 75


def snippets() -> dict[str, str]:
    return dict(SNIPPET.findall(PAGE.read_text()))


def run_snippet(name: str) -> dict:
    """Execute one snippet of the page; returns the names it defined."""
    namespace = {"__name__": f"interop_{name}"}
    exec(compile(snippets()[name], f"{PAGE}#{name}", "exec"), namespace)
    return namespace


def replay(turns, seed, **game_kwargs):
    """Step a raw game through ``turns`` ((agent, action) per step, episodes back to back).

    The game is reset with ``seed`` once and without a seed after each episode, as a library's
    collector does. Per step: the acting agent's observation before the action, every agent's
    reward of that step (``possible_agents`` order) and whether the step ended the episode.
    """
    game = teacher_student_v0.raw_env(**game_kwargs)
    game.reset(seed=seed)
    steps, ended = [], False
    for agent, action in turns:
        if ended:
            game.reset()
        assert game.agent_selection == agent
        observation = game.observe(agent)
        game.step(np.asarray(action, dtype=np.float32))
        ended = all(game.terminations.values())
        steps.append((observation, [game.rewards[a] for a in game.possible_agents], ended))
    game.close()
    return steps


def lockstep_games(**kwargs):
    """The same game in every observation format."""
    return {fmt: teacher_student_v0.raw_env(**SMALL, **kwargs, observation_format=fmt) for fmt in OBSERVATION_FORMATS}


# The page's snippets -------------------------------------------------------------------------


def test_every_python_block_of_the_page_is_a_run_snippet():
    page = PAGE.read_text()
    assert set(snippets()) == {"plain_loop", "torchrl", "tianshou", "supersuit"}
    assert page.count("```python") == len(snippets())


def test_plain_loop_snippet_sums_every_reward_of_the_episode():
    namespace = run_snippet("plain_loop")
    returns, env = namespace["returns"], namespace["env"]
    assert env.agents == []
    # Four trials: each gives its teacher -5 (student succeeded, student +5) or +5 (student 0).
    student = returns["student_0"]
    assert student in {0.0, 5.0, 10.0, 15.0, 20.0}
    assert {returns["teacher_0"], returns["teacher_1"]} <= {-10.0, 0.0, 10.0}
    assert returns["teacher_0"] + returns["teacher_1"] + 2 * student == 5.0 * 4


@pytest.mark.slow
def test_tianshou_collector_rewards_equal_the_games():
    namespace = run_snippet("tianshou")
    buffer, returns = namespace["collector"].buffer, namespace["returns"]
    data = buffer[np.arange(len(buffer))]
    agents = list(data.obs.agent_id)
    steps = replay(zip(agents, data.act), seed=42, **SNIPPET_GAME, observation_format="shared")

    np.testing.assert_array_equal(data.rew, np.array([rewards for _, rewards, _ in steps]))
    np.testing.assert_array_equal(data.terminated, [ended for _, _, ended in steps])
    np.testing.assert_array_equal(data.obs.obs.state, np.stack([obs["state"] for obs, _, _ in steps]))
    np.testing.assert_array_equal(data.obs.obs.role, np.stack([obs["role"] for obs, _, _ in steps]))
    ends = np.flatnonzero(data.terminated)
    assert len(ends) == 2 and ends[-1] == len(buffer) - 1
    episodes = np.split(np.asarray(data.rew), ends[:-1] + 1)
    np.testing.assert_array_equal(returns, [episode.sum(axis=0) for episode in episodes])
    student_trial_rewards = {rewards[2] for (obs, rewards, _), agent in zip(steps, agents)
                             if agent == "student_0" and any(rewards)}
    assert student_trial_rewards == {0.0, 5.0}, "the run should hold a success and a failure"


def test_torchrl_rollout_rewards_equal_the_games():
    with torch.random.fork_rng():
        torch.manual_seed(0)
        rollout = run_snippet("torchrl")["rollout"]
    names = ["teacher_0", "teacher_1", "student_0"]
    acting = rollout["agents", "mask"]
    assert bool((acting.sum(-1) == 1).all()), "exactly one agent acts per step"
    index = acting.long().argmax(-1)
    actions = rollout["agents", "action"][torch.arange(len(index)), index]
    turns = [(names[i], action.numpy()) for i, action in zip(index.tolist(), actions)]
    steps = replay(turns, seed=42, **SNIPPET_GAME, observation_format="shared")

    rewards = rollout["next", "agents", "reward"].squeeze(-1).numpy()
    np.testing.assert_array_equal(rewards, np.array([r for _, r, _ in steps], dtype=np.float32))
    states = rollout["agents", "observation", "state"][torch.arange(len(index)), index].numpy()
    np.testing.assert_array_equal(states, np.stack([obs["state"] for obs, _, _ in steps]))
    assert [ended for _, _, ended in steps] == [False] * (len(steps) - 1) + [True]
    assert bool(rollout["next", "done"][-1].all())


@pytest.mark.parametrize("observation_format", ["shared", "shared_flat"])
def test_torchrl_specs_hold_with_one_group_for_all_agents(observation_format):
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    game = teacher_student_v0.env(n_teachers=2, goals_per_teacher=1, teacher_steps=3, student_steps=4,
                                  observation_format=observation_format)
    env = PettingZooWrapper(env=game, group_map={"agents": ["teacher_0", "teacher_1", "student_0"]}, use_mask=True)
    check_env_specs(env, seed=0)
    env.close()


def test_supersuit_snippet_plays_whole_episode():
    env = run_snippet("supersuit")["env"]
    assert env.agents == []
    assert env.observation_space("teacher_0") == spaces.Box(0.0, 1.0, (4 * shared_flat_space(2).shape[0],), np.float32)


def test_supersuit_wrappers_give_the_scaled_stacked_clipped_values():
    import supersuit as ss

    game = dict(n_teachers=2, goals_per_teacher=1, teacher_steps=30, student_steps=10, observation_format="shared_flat")
    raw = teacher_student_v0.env(**game)
    wrapped = ss.clip_reward_v0(
        ss.frame_stack_v1(ss.normalize_obs_v0(teacher_student_v0.env(**game), env_min=-1.0, env_max=1.0), 3),
        lower_bound=-1, upper_bound=1,
    )
    space = raw.observation_space("teacher_0")
    width = space.shape[0]
    frames = {agent: [np.zeros(width)] * 3 for agent in raw.possible_agents}

    def push_next_agents_frame():
        """SuperSuit's AEC stack takes the next agent's observation after every step."""
        agent = raw.agent_selection
        scaled = (raw.observe(agent).astype(np.float64) - space.low) / (space.high - space.low) * 2.0 - 1.0
        frames[agent] = [*frames[agent][1:], scaled]

    rng = np.random.default_rng(0)
    raw.reset(seed=5)
    wrapped.reset(seed=5)
    push_next_agents_frame()
    rewards_seen = set()
    for agent in wrapped.agent_iter():
        observation, reward, termination, truncation, _ = wrapped.last()
        _, raw_reward, *_ = raw.last()
        assert agent == raw.agent_selection
        np.testing.assert_allclose(observation, np.concatenate(frames[agent]), rtol=0, atol=1e-6)
        assert reward == max(-1.0, min(1.0, raw_reward))
        rewards_seen.add(raw_reward)
        action = None if termination or truncation else rng.uniform([0, -0.6], [1, 0.6]).astype(np.float32)
        wrapped.step(action)
        raw.step(action)
        if raw.agents:
            push_next_agents_frame()
    assert rewards_seen >= {5.0, -5.0}, "clipping should have had +-5 to clip"
    raw.close()
    wrapped.close()


# The shared formats ---------------------------------------------------------------------------


@pytest.mark.parametrize("observation_format", ["shared", "shared_flat"])
def test_pettingzoo_api_test(observation_format):
    game = teacher_student_v0.env(n_teachers=2, goals_per_teacher=2, teacher_steps=5, student_steps=8,
                                  observation_format=observation_format)
    api_test(game, num_cycles=300)
    game.close()


@pytest.mark.parametrize("observation_format", ["shared", "shared_flat"])
def test_pettingzoo_seed_test(observation_format):
    seed_test(lambda: teacher_student_v0.env(n_teachers=2, goals_per_teacher=1, **SMALL,
                                             observation_format=observation_format), num_cycles=100)


@pytest.mark.parametrize("value", ["flat", "SHARED", None, 1])
def test_invalid_observation_format_raises_value_error_naming_it(value):
    with pytest.raises(ValueError, match="observation_format"):
        teacher_student_v0.raw_env(observation_format=value)


@pytest.mark.parametrize("n_teachers", [1, 3])
def test_shared_spaces_are_equal_for_every_agent(n_teachers):
    formats = [("shared", shared_space(n_teachers)), ("shared_flat", shared_flat_space(n_teachers))]
    for observation_format, expected in formats:
        game = teacher_student_v0.raw_env(n_teachers=n_teachers, **SMALL, observation_format=observation_format)
        agent_spaces = [game.observation_space(agent) for agent in game.possible_agents]
        assert all(space == expected for space in agent_spaces)
        assert len({id(space) for space in agent_spaces}) == len(agent_spaces), "each agent its own object"
        game.close()
    assert shared_flat_space(n_teachers).shape == (MAP_VALUES + n_teachers + 1 + 9,)
    assert shared_flat_space(n_teachers).dtype == np.float32


def test_shared_formats_pad_with_exact_zeros_and_equal_per_agent_elsewhere():
    games = lockstep_games(n_teachers=2, goals_per_teacher=2)
    for game in games.values():
        game.reset(seed=7)
    n_roles = 3
    rng = np.random.default_rng(1)
    checked = 0
    while games["per_agent"].agents:
        for role, agent in enumerate(games["per_agent"].possible_agents):
            own = games["per_agent"].observe(agent)
            shared = games["shared"].observe(agent)
            flat = games["shared_flat"].observe(agent)
            assert shared in games["shared"].observation_space(agent)
            assert flat in games["shared_flat"].observation_space(agent)
            assert shared["state"].dtype == np.float32 and shared["occupancy"].dtype == np.uint8
            if agent == "student_0":
                np.testing.assert_array_equal(shared["state"], own["state"])
                np.testing.assert_array_equal(shared["occupancy"], own["occupancy"])
            else:
                np.testing.assert_array_equal(shared["state"][:7], own["state"])
                np.testing.assert_array_equal(shared["state"][7:], [0.0, 0.0])
                np.testing.assert_array_equal(shared["occupancy"][:2], own["occupancy"])
                assert not shared["occupancy"][2].any()
            np.testing.assert_array_equal(shared["role"], np.eye(n_roles, dtype=np.float32)[role])
            # The flat layout: occupancy (channel, row, column), role, state.
            np.testing.assert_array_equal(flat[:MAP_VALUES], shared["occupancy"].reshape(-1))
            np.testing.assert_array_equal(flat[MAP_VALUES:MAP_VALUES + n_roles], shared["role"])
            np.testing.assert_array_equal(flat[MAP_VALUES + n_roles:], shared["state"])
            unflat = spaces.unflatten(shared_space(2), flat)
            for key in shared:
                np.testing.assert_array_equal(unflat[key], shared[key])
            checked += 1
        agent = games["per_agent"].agent_selection
        done = games["per_agent"].terminations[agent]
        action = None if done else rng.uniform([0, -0.6], [1, 0.6]).astype(np.float32)
        for game in games.values():
            assert game.agent_selection == agent
            game.step(action)
    assert checked > 3 * (2 * 2 * SMALL["teacher_steps"])
    for game in games.values():
        game.close()


def test_shared_formats_do_not_change_the_play():
    """Same seed and actions: the same turns, rewards and infos in every format."""
    games = lockstep_games(n_teachers=1, goals_per_teacher=3, goal_offset=(0.6, 0.8))
    for game in games.values():
        game.reset(seed=3)
    rng = np.random.default_rng(2)
    while games["per_agent"].agents:
        agent = games["per_agent"].agent_selection
        done = games["per_agent"].terminations[agent]
        action = None if done else rng.uniform([0, -0.6], [1, 0.6]).astype(np.float32)
        for game in games.values():
            game.step(action)
        reference = games["per_agent"]
        for game in games.values():
            assert game.agent_selection == reference.agent_selection
            assert game.rewards == reference.rewards
            assert game.terminations == reference.terminations
            for name, info in reference.infos.items():
                assert {k: v for k, v in game.infos[name].items() if k != "goal"} == {
                    k: v for k, v in info.items() if k != "goal"}
                np.testing.assert_array_equal(game.infos[name]["goal"], info["goal"])
    assert all(not game.agents for game in games.values())
    for game in games.values():
        game.close()
