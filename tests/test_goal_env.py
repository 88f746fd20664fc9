import math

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
     ({"render_mode": "ansi"}, "render_mode")],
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


def test_without_maps_the_env_gives_the_same_states_and_zero_maps():
    drawn, blank = GoalReachingEnv(layout="random"), GoalReachingEnv(layout="random", maps=False)
    check_env(blank)
    rng = np.random.default_rng(0)
    (a, _), (b, _) = drawn.reset(seed=4), blank.reset(seed=4)
    for action in rng.uniform([0, -0.6], [1, 0.6], size=(30, 2)):
        assert np.array_equal(a["state"], b["state"]) and a["occupancy"].any() and not b["occupancy"].any()
        (a, ra, ta, _, _), (b, rb, tb, _, _) = drawn.step(action), blank.step(action)
        assert (ra, ta) == (rb, tb)
    drawn.close()
    blank.close()


def _goals(env, seeds):
    """The goals of resets with these seeds (None: the next reset, no new seed)."""
    return [(env.reset(seed=seed), env.goal)[1] for seed in seeds]


SEEDS = (5, None, None, None)
PINNED = {
    "empty": [(-4.283972398237, -8.921385952367), (-9.024845785457, 9.983522301301),
              (9.483723865185, 7.953552162171), (3.533787036621, -8.783945740839)],
    "random": [(9.483723865185, 7.953552162171), (0.067279311073, -1.266658956487),
               (9.020459623916, -2.011494768424), (2.250356083306, 8.820019504852)],
}
"""The goals GoalReaching-v0 drew before ``goal_distance`` existed (seed 5, then three resets)."""


@pytest.mark.parametrize("layout", ["empty", "random"])
def test_goal_distance_none_draws_the_goals_drawn_without_it(layout):
    absent = _goals(GoalReachingEnv(layout=layout, maps=False), SEEDS)
    given = _goals(GoalReachingEnv(layout=layout, maps=False, goal_distance=None), SEEDS)
    assert absent == given
    assert np.allclose(absent, PINNED[layout], rtol=0, atol=1e-11)


@pytest.mark.parametrize("layout", ["empty", "random"])
def test_goal_distance_draws_free_reachable_goals_that_far_from_the_start(layout):
    from amtc.envs.reachability import is_reachable

    env = GoalReachingEnv(layout=layout, maps=False, goal_distance=(2.0, 5.0))
    for seed in (0, *[None] * 24):
        _, info = env.reset(seed=seed)
        start = env.world.position
        assert 2.0 <= math.dist(start, env.goal) <= 5.0
        assert env.world.clearance(*env.goal) >= env.goal_margin
        assert is_reachable(env.world.layout, start, env.goal)
        assert info["distance"] == pytest.approx(math.dist(start, env.goal))
    again = GoalReachingEnv(layout=layout, maps=False, goal_distance=(2.0, 5.0))
    assert _goals(again, SEEDS) == _goals(env, SEEDS)
    env.close()


@pytest.mark.parametrize("value", [(0.5, 3.0), (1.0, 3.0), (3.0, 2.0), (3.0, 3.0), (2.0, math.inf),
                                   (2.0,), (1.0, 2.0, 3.0), "near", 4.0, (2.0, "x")])
def test_bad_goal_distances_are_refused_by_name(value):
    with pytest.raises(ValueError, match="goal_distance"):
        GoalReachingEnv(layout="empty", goal_distance=value)
