"""The goal-dict form of GoalReaching-v0: the Gymnasium-Robotics convention any HER code relies on."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import amtc  # noqa: F401  (registers amtc/GoalReaching-v0)
from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.envs.observations import student_space

RADIUS = 1.0


def goal_dict_env(**kwargs) -> GoalReachingEnv:
    return GoalReachingEnv(layout="empty", observation_format="goal_dict", **kwargs)


def pursuit_action(observation: dict) -> np.ndarray:
    """Throttle 0.6, steer twice the goal's bearing in the car's frame: reaches most near goals."""
    x, y, yaw = observation["achieved_goal"][0], observation["achieved_goal"][1], observation["observation"][4] * np.pi
    gx, gy = observation["desired_goal"]
    bearing = np.angle(np.exp(1j * (np.arctan2(gy - y, gx - x) - yaw)))
    return np.array([0.6, np.clip(2.0 * bearing, -0.6, 0.6)], np.float32)


def test_registered_goal_dict_form_passes_check_env():
    env = gym.make("amtc/GoalReaching-v0", observation_format="goal_dict", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    assert set(env.observation_space.spaces) == {"observation", "achieved_goal", "desired_goal"}
    env.close()


def test_goal_dict_holds_the_default_forms_car_values_and_the_exact_goals():
    student, goal_dict = GoalReachingEnv(layout="empty"), goal_dict_env()
    first, _ = student.reset(seed=7)
    second, _ = goal_dict.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(30):
        assert np.array_equal(second["observation"], first["state"][:7])
        assert np.array_equal(second["desired_goal"], np.asarray(goal_dict.goal, np.float64))
        assert np.array_equal(second["achieved_goal"], np.asarray(goal_dict.world.position, np.float64))
        assert np.array_equal(second["achieved_goal"].astype(np.float32), first["state"][:2])
        action = rng.uniform(student.action_space.low, student.action_space.high)
        first, *_ = student.step(action)
        second, *_ = goal_dict.step(action)
    student.close()
    goal_dict.close()


def test_default_form_is_unchanged():
    env = GoalReachingEnv(layout="empty")
    observation, _ = env.reset(seed=0)
    assert set(observation) == {"state", "occupancy"}
    assert env.observation_space == student_space()
    assert observation["state"].shape == (9,) and observation["occupancy"].shape == (3, 75, 75)
    env.close()


def test_compute_reward_equals_the_step_reward_on_real_rollouts():
    env = goal_dict_env(max_steps=40)
    achieved, desired, rewards, terminated_flags = [], [], [], []
    for seed in range(6):
        observation, info = env.reset(seed=seed, options={"pose": (0.0, 0.0, 0.0),
                                                          "goal": (2.0 + 0.4 * seed, 1.0 - 0.5 * seed)})
        done = False
        while not done:
            observation, reward, terminated, truncated, info = env.step(pursuit_action(observation))
            achieved.append(observation["achieved_goal"])
            desired.append(observation["desired_goal"])
            rewards.append(reward)
            terminated_flags.append(terminated)
            assert env.compute_reward(observation["achieved_goal"], observation["desired_goal"], info) == reward
            done = terminated or truncated
    rewards, terminated_flags = np.array(rewards), np.array(terminated_flags)
    assert terminated_flags.sum() >= 3 and (rewards == 0).sum() > 50  # successes and failures both seen
    batch = env.compute_reward(np.stack(achieved), np.stack(desired), [{}] * len(rewards))
    assert batch.shape == rewards.shape and np.array_equal(batch, rewards)
    assert np.array_equal(env.compute_terminated(np.stack(achieved), np.stack(desired), None), terminated_flags)
    env.close()


def test_compute_reward_is_vectorised_with_reached_semantics():
    env = goal_dict_env(success_reward=5.0, failure_reward=-1.0)
    desired = np.zeros((2, 3, 2))
    achieved = np.array([[[1.0, 0.0], [0.0, -0.6], [0.8, 0.6]],       # on the boundary counts
                         [[1.0 + 1e-9, 0.0], [3.0, 4.0], [0.0, 0.0]]])
    expected = np.array([[5.0, 5.0, 5.0], [-1.0, -1.0, 5.0]])
    assert np.array_equal(env.compute_reward(achieved, desired, None), expected)
    assert np.array_equal(env.compute_terminated(achieved, desired, None), expected == 5.0)
    assert env.compute_reward(achieved[1, 1], desired[1, 1], {}).shape == ()
    env.close()


@pytest.mark.parametrize("achieved, desired", [(np.zeros((4, 2)), np.zeros((3, 2))),
                                               (np.zeros((4, 3)), np.zeros((4, 3))),
                                               (np.float64(0.0), np.float64(0.0))])
def test_goal_arrays_of_the_wrong_shape_are_refused(achieved, desired):
    env = goal_dict_env()
    with pytest.raises(ValueError, match=r"achieved_goal and desired_goal must both have shape \(\.\.\., 2\)"):
        env.compute_reward(achieved, desired, None)
    env.close()


@pytest.mark.parametrize("value", ["goal-dict", None, 3])
def test_an_unknown_observation_format_is_named(value):
    with pytest.raises(ValueError, match="observation_format must be one of"):
        GoalReachingEnv(observation_format=value)


def test_sb3_her_replay_buffer_trains_td3_and_relabels_with_compute_reward():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.noise import NormalActionNoise

    env = goal_dict_env(max_steps=40)
    model = sb3.TD3("MultiInputPolicy", env, replay_buffer_class=sb3.HerReplayBuffer,
                    replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                    batch_size=64, learning_starts=100, buffer_size=2000, seed=0, device="cpu",
                    action_noise=NormalActionNoise(np.zeros(2), np.full(2, 0.1)),
                    policy_kwargs=dict(net_arch=[32, 32]))
    model.learn(total_timesteps=300)
    assert model.num_timesteps == 300
    buffer = model.replay_buffer
    samples = buffer.sample(1000)
    rewards = samples.rewards.numpy()[:, 0]
    next_achieved = samples.next_observations["achieved_goal"].numpy()
    desired = samples.observations["desired_goal"].numpy()
    distance = np.hypot(*(next_achieved - desired).T)
    assert np.array_equal(rewards, np.where(distance <= RADIUS, 5.0, 0.0).astype(np.float32))
    real = int(round((1 - buffer.her_ratio) * 1000))  # SB3 puts the real samples first
    assert rewards[real:].mean() > rewards[:real].mean()  # relabelled goals the car did reach
    assert np.array_equal(rewards, env.compute_reward(next_achieved, desired, None).astype(np.float32))
    env.close()
