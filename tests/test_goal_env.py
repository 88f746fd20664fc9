import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import amtc  # noqa: F401  (registers amtc/GoalReaching-v0)
from amtc.envs.goal_reaching import GoalReachingEnv


def test_registered_env_passes_check_env():
    env = gym.make("amtc/GoalReaching-v0", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_goal_given_at_the_start_is_reached_at_once_with_reward():
    env = GoalReachingEnv(layout="empty")
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0), "goal": (0.5, 0.0)})
    _, reward, terminated, truncated, info = env.step([0.0, 0.0])
    assert (reward, terminated, truncated, info["success"]) == (5.0, True, False, True)
    env.close()


def test_idle_car_truncates_after_max_steps_with_no_reward():
    env = GoalReachingEnv(layout="empty", max_steps=20)
    obs, info = env.reset(seed=1, options={"pose": (0.0, 0.0, 0.0), "goal": (6.0, 6.0)})
    assert np.array_equal(obs["state"][7:], np.array([6.0, 6.0], np.float32))
    rewards = []
    for step in range(20):
        _, reward, terminated, truncated, _ = env.step([0.0, 0.0])
        rewards.append(reward)
        assert not terminated
        assert truncated == (step == 19)
    assert sum(rewards) == 0.0
    env.close()


def test_sampled_goals_are_free_and_seeded():
    env = GoalReachingEnv()
    goals = []
    for seed in (3, 3, 4):
        _, info = env.reset(seed=seed)
        goal = tuple(info["goal"])
        assert env.world.clearance(*goal) >= env.goal_margin - 1e-6
        assert info["distance"] > env.success_radius
        goals.append(goal)
    assert goals[0] == goals[1] != goals[2]
    env.close()


@pytest.mark.parametrize("goal", [(40.0, 0.0), (np.nan, 1.0), "north"])
def test_bad_goals_are_refused(goal):
    env = GoalReachingEnv(layout="empty")
    with pytest.raises(ValueError, match="goal"):
        env.reset(seed=0, options={"goal": goal})
    env.close()


@pytest.mark.parametrize(
    "kwargs, name",
    [({"max_steps": 0}, "max_steps"), ({"success_radius": -1.0}, "success_radius"),
     ({"render_mode": "human"}, "render_mode")],
)
def test_bad_arguments_are_named(kwargs, name):
    with pytest.raises(ValueError, match=name):
        GoalReachingEnv(**kwargs)


@pytest.mark.parametrize("goal", [(5.0, 5.0), (5.5, 5.5), (11.5, 0.0)])
def test_a_goal_inside_a_box_or_outside_the_walls_is_refused(goal):
    env = GoalReachingEnv(layout="empty")
    with pytest.raises(ValueError, match="not in the free space"):
        env.reset(seed=0, options={"layout": [(5.0, 5.0, 1.0, 1.0)], "goal": goal, "pose": (0.0, 0.0, 0.0)})
    env.close()


@pytest.mark.parametrize("name", ["success_radius", "success_reward", "failure_reward"])
def test_a_string_number_is_a_clear_error(name):
    with pytest.raises(ValueError, match=f"{name} must be a number"):
        GoalReachingEnv(**{name: "1.0"})


def test_stepping_a_finished_episode_raises():
    env = GoalReachingEnv(layout="empty", max_steps=3)
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0), "goal": (0.5, 0.0)})
    assert env.step([0.0, 0.0])[2]  # terminated
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0, 0.0])
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0), "goal": (8.0, 8.0)})
    for _ in range(3):
        _, _, terminated, truncated, _ = env.step([0.0, 0.0])
    assert truncated and not terminated
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0, 0.0])
    env.close()
