"""Property-based tests: arbitrary actions, seeds and reset options never crash the physics,
raise only the documented ``ValueError``, and never give an observation outside its space."""

import math

import numpy as np
import pybullet as p
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amtc import teacher_student_v0
from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.envs.observations import teacher_space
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
_CACHE = {}


def cached(name, make):
    if name not in _CACHE:
        _CACHE[name] = make()
    return _CACHE[name]


def assert_alive(world):
    assert p.isConnected(physicsClientId=world.client)


def attempt(call):
    """Run ``call``; only ValueError is a documented error."""
    try:
        call()
        return True
    except ValueError:
        return False


@SETTINGS
@given(seed=seeds, opts=options, steps=st.lists(actions, max_size=6))
def test_world_survives_anything(seed, opts, steps):
    world = cached("world", lambda: CarWorld(seed=0))
    world_options = None if opts is None else {k: v for k, v in opts.items() if k != "goal"}
    attempt(lambda: world.reset(seed=seed, options=world_options))
    for action in steps:
        attempt(lambda: world.step(action))
    assert_alive(world)
    observation = {"state": world.state(), "occupancy": world.occupancy()}
    state = observation["state"]
    assert np.all(np.isfinite(state))
    clipped = teacher_space()
    assert clipped["occupancy"].contains(observation["occupancy"])
    assert abs(state[2]) <= 1 and abs(state[3]) <= 1 and abs(state[4]) <= 1


@SETTINGS
@given(seed=seeds, opts=options, steps=st.lists(actions, max_size=6))
def test_goal_env_survives_anything(seed, opts, steps):
    env = cached("goal_env", lambda: GoalReachingEnv(max_steps=5))
    if not attempt(lambda: env.reset(seed=seed, options=opts)):
        env.reset(seed=0)
    for action in steps:
        result = []
        if attempt(lambda: result.append(env.step(action))):
            observation, reward, terminated, truncated, _ = result[0]
            assert env.observation_space.contains(observation)
            assert reward in (0.0, 5.0)
            if terminated or truncated:
                env.reset()
    assert_alive(env.world)


@SETTINGS
@given(seed=seeds, steps=st.lists(actions, max_size=25))
def test_teacher_student_game_survives_anything(seed, steps):
    game = cached("game", lambda: teacher_student_v0.env(teacher_steps=3, student_steps=3,
                                                        goals_per_teacher=1, n_teachers=2))
    if not attempt(lambda: game.reset(seed=seed)):
        game.reset(seed=0)
    for action in steps:
        if not game.agents:
            game.reset()
        agent = game.agent_selection
        done = game.terminations[agent] or game.truncations[agent]
        attempt(lambda: game.step(None if done else action))
        for name in game.agents:
            observation = game.observe(name)
            assert game.observation_space(name).contains(observation), name
        assert all(math.isfinite(v) for v in game.rewards.values())
    assert_alive(game.unwrapped.world)
