"""The envs' contracts across worlds: one action check, goal-env detection, arguments that do not
apply, reset option errors and human rendering."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env

import amtc  # noqa: F401  (registers amtc/GoalReaching-v0)
from amtc import teacher_student_v0
from amtc.envs.car import check_action
from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.envs.world import CarWorld
from amtc.envs.worlds import PlanarWorld, WorldSpec

SMALL = dict(teacher_steps=4, student_steps=6)
BAD_ACTIONS = [
    ({"a": 1}, "real numbers"),
    (np.array([0.5, 0.1], dtype=object), "real numbers"),
    ("go", "real numbers"),
    (["0.5", "0.1"], "real numbers"),
    ([True, False], "real numbers"),
    (np.array([0.5 + 0j, 0.1]), "real numbers"),
    ([0.5, None], "real numbers"),
    ([[0.5], [0.1, 0.2]], "numeric"),
    ([0.5], "shape"),
    ([np.nan, 0.0], "finite"),
]


def maze():
    pytest.importorskip("gymnasium_robotics")


# A. One action check ---------------------------------------------------------------------------


@pytest.mark.parametrize("action, message", BAD_ACTIONS)
def test_the_maze_world_refuses_what_the_car_refuses(action, message):
    maze()
    from amtc.envs.point_maze import PointMazeWorld

    world = PointMazeWorld("UMaze", seed=0)
    before = world.snapshot().physics.copy()
    with pytest.raises(ValueError, match=f"action must .*{message}"):
        world.step(action)
    assert np.array_equal(world.snapshot().physics, before) and world.steps == 0
    world.close()


@pytest.mark.parametrize("world", ["car", "point_maze"])
@pytest.mark.parametrize("action, message", BAD_ACTIONS)
def test_the_game_and_the_student_alone_refuse_bad_actions_in_every_world(world, action, message):
    if world == "point_maze":
        maze()
    game = teacher_student_v0.env(world=world, **SMALL)
    game.reset(seed=0)
    before, agent = game.unwrapped.world.state(), game.agent_selection
    with pytest.raises(ValueError, match=message):
        game.step(action)
    assert np.array_equal(game.unwrapped.world.state(), before) and game.agent_selection == agent
    game.close()
    env = GoalReachingEnv(world=world, max_steps=5)
    env.reset(seed=0)
    before = env.world.state()
    with pytest.raises(ValueError, match=message):
        env.step(action)
    assert np.array_equal(env.world.state(), before) and env.world.steps == 0
    env.close()


def test_the_car_keeps_its_messages():
    for action, text in [
        ("go", "action must be real numbers [throttle, steer], got 'go' (<U2)"),
        ([0.5], "action must have shape (2,) [throttle, steer], got shape (1,)"),
        ([np.nan, 0.0], "action must be finite, got [nan, 0.0]"),
    ]:
        with pytest.raises(ValueError) as raised:
            check_action(action)
        assert str(raised.value) == text


def test_valid_maze_actions_step_exactly_as_gymnasium_robotics_does():
    maze()
    from amtc.envs.point_maze import PointMazeWorld

    world = PointMazeWorld("UMaze", seed=0)
    world.reset(seed=1)
    start = world.snapshot()
    actions = [[3.0, -2.0], (0.25, 1), np.array([-0.7, 0.9], np.float32), [1, -1]]
    ours = [world.step(action).copy() for action in actions]
    world.restore(start)
    raw = []
    for action in actions:
        world._point.step(np.asarray(action, dtype=np.float64))
        raw.append(world.state())
    assert all(np.array_equal(a, b) for a, b in zip(ours, raw))
    world.close()


class Dot(PlanarWorld):
    """A point moved by its action, stepped through the base's action check."""

    def place(self, x, y, heading=0.0):
        self.xy, self.path = np.array([x, y]), [(float(x), float(y))]

    def step(self, action):
        self.xy = self.xy + 0.1 * self.check_action(action)
        self.steps += 1
        self.path.append(self.position)
        return self.state()

    def snapshot(self):
        return self.xy.copy(), list(self.path), self.steps

    def restore(self, snapshot):
        xy, path, self.steps = snapshot
        self.xy, self.path = xy.copy(), list(path)

    @property
    def position(self):
        return float(self.xy[0]), float(self.xy[1])

    def state(self):
        return self.xy.astype(np.float32)


DOT = WorldSpec(name="dot", state_low=np.full(2, -2, np.float32), state_high=np.full(2, 2, np.float32),
                action_low=np.full(2, -1, np.float32), action_high=np.full(2, 1, np.float32), half_extent=(2.0, 2.0),
                observation_bound=(2.0, 2.0), heading=None, velocity=(0, 1), pose_free=(), time_step=0.1)


@pytest.mark.parametrize("action, message", BAD_ACTIONS)
def test_a_planar_world_gets_the_same_check(action, message):
    from amtc.envs.worlds import check_world_action

    world = Dot(DOT, seed=0)
    before = world.state()
    with pytest.raises(ValueError, match=f"action must .*{message}"):
        world.step(action)
    assert np.array_equal(world.state(), before)
    with pytest.raises(ValueError, match="finite" if message == "finite" else "a dot action"):
        check_world_action(action, DOT)


def test_a_planar_world_s_actions_are_clipped_to_its_box():
    world = Dot(DOT, seed=0)
    assert np.array_equal(world.check_action([3, -0.5]), [1.0, -0.5])


# B. Goal-env detection and bounded goals ------------------------------------------------------


@pytest.mark.parametrize("kwargs", [dict(layout="empty"), dict(layout="racetrack"), dict(world="point_maze")])
def test_sb3_check_env_passes_on_the_default_form(kwargs):
    check_env = pytest.importorskip("stable_baselines3.common.env_checker").check_env

    if kwargs.get("world") == "point_maze":
        maze()
    env = gym.make("amtc/GoalReaching-v0", **kwargs)
    assert not hasattr(env.unwrapped, "compute_reward")
    assert not hasattr(env.unwrapped, "compute_terminated")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env)
    env.close()


@pytest.mark.parametrize("world", ["car", "point_maze"])
def test_sb3_and_gymnasium_check_the_goal_dict_form(world):
    check_env = pytest.importorskip("stable_baselines3.common.env_checker").check_env

    if world == "point_maze":
        maze()
    env = gym.make("amtc/GoalReaching-v0", world=world, observation_format="goal_dict")
    goal_env = env.unwrapped
    assert isinstance(goal_env, GoalReachingEnv) and hasattr(goal_env, "compute_reward")
    bound = np.array(goal_env.world_spec.observation_bound)
    for key in ("achieved_goal", "desired_goal"):
        space = env.observation_space[key]
        assert np.array_equal(space.high, bound) and np.array_equal(space.low, -bound)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(goal_env)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gymnasium_check_env(goal_env, skip_render_check=True)
    assert not [w for w in caught if "infinity" in str(w.message)]
    env.close()


def test_goal_dict_by_position_still_gives_the_goal_env():
    env = GoalReachingEnv("empty", 375, 1.0, 5.0, 0.0, None, None, None, "goal_dict")
    assert hasattr(env, "compute_reward") and set(env.observation_space.spaces) >= {"achieved_goal"}
    env.close()


# C. Arguments that do not apply ---------------------------------------------------------------


@pytest.mark.parametrize("make", [teacher_student_v0.env, GoalReachingEnv])
def test_a_maze_is_refused_in_the_car_world(make):
    with pytest.raises(ValueError, match="maze.*car world"):
        make(maze="Nope")
    with pytest.raises(ValueError, match="maze.*car world"):
        make(world="car", maze="Medium")
    for default in ("UMaze", None):
        make(maze=default).close()


# D. Reset options ----------------------------------------------------------------------------


def test_unknown_reset_options_list_every_option_the_reset_takes():
    env = GoalReachingEnv(layout="empty")
    with pytest.raises(ValueError, match=r"\['bogus'\]; known: \['goal', 'layout', 'pose'\]"):
        env.reset(options={"bogus": 1})
    env.close()
    world = CarWorld(layout="empty")
    with pytest.raises(ValueError, match=r"known: \['layout', 'pose'\]"):
        world.reset(options={"bogus": 1})
    world.close()


def test_unknown_reset_options_in_the_maze_list_every_option():
    maze()
    env = GoalReachingEnv(world="point_maze")
    with pytest.raises(ValueError, match=r"known: \['goal', 'layout', 'pose'\]"):
        env.reset(options={"bogus": 1})
    with pytest.raises(ValueError, match=r"known: \['layout', 'pose'\]"):
        env.world.reset(options={"bogus": 1})
    env.close()


# E. Human rendering -----------------------------------------------------------------------------


@pytest.fixture
def agg(monkeypatch):
    import matplotlib
    import matplotlib.pyplot as plt

    monkeypatch.setenv("MPLBACKEND", "Agg")
    backend = matplotlib.get_backend()
    matplotlib.use("Agg")
    yield plt
    plt.close("all")
    matplotlib.use(backend)


def test_human_rendering_shows_the_rgb_frames(agg):
    game = teacher_student_v0.env(render_mode="human", **SMALL)
    game.reset(seed=0)
    game.step(np.array([1.0, 0.0], np.float32))
    assert game.render() is None
    shown = agg.gcf().axes[0].images[0].get_array()
    game.unwrapped.render_mode = "rgb_array"
    assert np.array_equal(np.asarray(shown), game.render())
    game.close()
    assert not agg.get_fignums()


def test_goal_reaching_renders_for_humans(agg):
    env = gym.make("amtc/GoalReaching-v0", layout="empty", render_mode="human", max_steps=3)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert env.render() is None and agg.get_fignums()
    env.close()
    assert not agg.get_fignums()
    human = gym.make("amtc/GoalReaching-v0", layout="empty", render_mode="human")
    gymnasium_check_env(human.unwrapped, skip_render_check=False)
    human.close()
