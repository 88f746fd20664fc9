"""Property-based tests: arbitrary actions, seeds and reset options never crash the physics,
raise only the documented ``ValueError``, and never give an observation outside its space."""

import math

import numpy as np
import pybullet as p
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amtc import teacher_student_v0
from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.envs.observations import teacher_space
from amtc.envs.rules import reached, reached_all
from amtc.envs.world import CarWorld

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-2.0, 2.0),
    st.integers(-10**6, 10**6),
)
actions = st.one_of(
    st.lists(numbers, min_size=2, max_size=2),
    st.lists(numbers, min_size=0, max_size=4),
    st.tuples(st.floats(-1, 2), st.floats(-1, 1)).map(np.array),
    st.just("full throttle"),
    st.just(None),
    st.lists(st.lists(st.floats(0, 1), min_size=2, max_size=2), min_size=1, max_size=2),
)
seeds = st.one_of(st.none(), st.integers(-5, 2**40))
poses = st.one_of(
    st.tuples(st.floats(-15, 15), st.floats(-15, 15), st.floats(-10, 10)),
    st.lists(numbers, max_size=4),
    st.text(max_size=3),
)
layouts = st.one_of(
    st.sampled_from(["random", "racetrack", "empty", "moon"]),
    st.lists(st.tuples(st.floats(-12, 12), st.floats(-12, 12)), max_size=3),
)
options = st.one_of(
    st.none(),
    st.fixed_dictionaries({}, optional={"pose": poses, "layout": layouts, "goal": poses, "colour": st.just(1)}),
)

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def valid_action(action) -> bool:
    """The documented contract, written independently of the code: two finite real numbers."""
    if action is None or isinstance(action, str):
        return False
    array = np.asarray(action, dtype=object)
    if array.shape != (2,):
        return False
    return all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
               and math.isfinite(v) for v in array.tolist())


def assert_alive(world):
    assert p.isConnected(physicsClientId=world.client)


def valid_seed(seed) -> bool:
    return seed is None or seed >= 0


def step_as_documented(step, action, snapshot):
    """A valid action steps; an invalid one raises ValueError and changes nothing."""
    if valid_action(action):
        return step(action)
    before = snapshot()
    with pytest.raises(ValueError):
        step(action)
    after = snapshot()
    assert all(np.array_equal(a, b) for a, b in zip(before, after)), "a refused action changed the state"
    return None


def reset_as_documented(reset, seed, options) -> None:
    """A valid seed without options must reset; anything else resets or raises ValueError, after
    which a plain reset must work."""
    if valid_seed(seed) and options is None:
        reset(seed=seed)
        return
    try:
        reset(seed=seed, options=options)
    except ValueError:
        reset(seed=0)


def yaw_of(quaternion) -> float:
    x, y, z, w = quaternion
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@SETTINGS
@given(seed=seeds, opts=options, steps=st.lists(actions, max_size=6))
def test_world_survives_anything(seed, opts, steps):
    world = CarWorld(seed=0)
    try:
        world_options = None if opts is None else {k: v for k, v in opts.items() if k != "goal"}
        reset_as_documented(world.reset, seed, world_options)
        for action in steps:
            step_as_documented(world.step, action, lambda: (world.state(), world.occupancy()))
        assert_alive(world)
        state = world.state()
        position, orientation = p.getBasePositionAndOrientation(world.car.body, physicsClientId=world.client)
        assert np.allclose(state[:2], position[:2], atol=1e-5), "state x, y is not the car's position"
        assert math.isclose(state[4] * math.pi, yaw_of(orientation), abs_tol=1e-4), "state yaw is not the car's"
        assert max(abs(state[0]), abs(state[1])) < 11.0, "the car left the arena"
        assert teacher_space()["occupancy"].contains(world.occupancy())
    finally:
        world.close()


@SETTINGS
@given(seed=seeds, opts=options, steps=st.lists(actions, max_size=6))
def test_goal_env_survives_anything(seed, opts, steps):
    env = GoalReachingEnv(max_steps=5)
    try:
        reset_as_documented(env.reset, seed, opts)
        for action in steps:
            result = step_as_documented(env.step, action, lambda: (env.world.state(),))
            if result is not None:
                observation, reward, terminated, truncated, info = result
                assert env.observation_space.contains(observation)
                assert reward == (5.0 if terminated else 0.0) and info["success"] == terminated
                if terminated or truncated:
                    env.reset()
        assert_alive(env.world)
    finally:
        env.close()


@SETTINGS
@given(seed=seeds, steps=st.lists(actions, max_size=25))
def test_teacher_student_game_survives_anything(seed, steps):
    game = teacher_student_v0.env(teacher_steps=3, student_steps=3, goals_per_teacher=1, n_teachers=2)
    try:
        if valid_seed(seed):
            game.reset(seed=seed)
        else:
            with pytest.raises(ValueError):
                game.reset(seed=seed)
            game.reset(seed=0)
        for action in steps:
            if not game.agents:
                game.reset()
            agent = game.agent_selection
            if game.terminations[agent] or game.truncations[agent]:
                game.step(None)
                continue
            step_as_documented(game.step, action,
                               lambda: (game.unwrapped.world.state(), np.array(game.agent_selection)))
            for name in game.agents:
                observation = game.observe(name)
                assert game.observation_space(name).contains(observation), name
            assert all(math.isfinite(v) for v in game.rewards.values())
        assert_alive(game.unwrapped.world)
    finally:
        game.close()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-11, 11, width=32), st.floats(-11, 11, width=32),
                          st.floats(-11, 11, width=32), st.floats(-11, 11, width=32)), min_size=1, max_size=20),
       st.sampled_from([0.5, 1.0, 1.5]))
def test_reached_all_decides_as_reached_pair_by_pair(pairs, radius):
    positions = np.array([pair[:2] for pair in pairs], dtype=np.float32)
    goals = np.array([pair[2:] for pair in pairs], dtype=np.float32)
    expected = [reached(position.tolist(), goal.tolist(), radius)[0] for position, goal in zip(positions, goals)]
    assert reached_all(positions, goals, radius).tolist() == expected


def test_reached_all_on_the_boundary_defers_to_reached():
    goal = np.array([0.0, 0.0], dtype=np.float32)
    positions = np.array([[1.0, 0.0], [0.6, 0.8], [np.nextafter(np.float32(1.0), np.float32(2.0)), 0.0]],
                         dtype=np.float32)
    assert reached_all(positions, goal, 1.0).tolist() == [reached(p.tolist(), goal.tolist(), 1.0)[0] for p in positions]
