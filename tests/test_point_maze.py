"""PointMaze as a world: exact snapshots, seeded resets, the maze's geometry."""

import numpy as np
import pytest

pytest.importorskip("gymnasium_robotics")

from game_replay import play, same_play

from amtc.envs.point_maze import MAZES, PointMazeWorld


@pytest.fixture
def world():
    world = PointMazeWorld("UMaze", seed=0)
    yield world
    world.close()


def actions(n, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 2))


def test_restore_replays_the_same_actions_bit_identically(world):
    world.reset(seed=3)
    start = world.snapshot()
    first = [world.step(a).copy() for a in actions(150)]
    world.restore(start)
    second = [world.step(a).copy() for a in actions(150)]
    assert all(np.array_equal(a, b) for a, b in zip(first, second))
    assert not np.array_equal(first[0], first[-1])  # the ball moved
    assert len(world.path) == 151 and world.path[-1] == world.position


def test_the_same_seed_gives_the_same_start_and_another_seed_another(world):
    world.reset(seed=5)
    one = world.state()
    world.reset(seed=5)
    assert np.array_equal(world.state(), one) and np.all(one[2:] == 0)
    world.reset(seed=6)
    assert not np.array_equal(world.state(), one)
    assert world.cell_of(*world.position) is not None


def test_a_saved_world_continues_exactly_in_a_new_one(world):
    world.reset(seed=1)
    start = world.snapshot()
    for a in actions(40):
        world.step(a)
    state = world.state_dict([start])
    again = PointMazeWorld("UMaze")
    (start_again,) = again.load_state_dict(state)
    assert np.array_equal(again.state(), world.state())
    for a in actions(60, seed=1):
        assert np.array_equal(again.step(a), world.step(a))
    again.restore(start_again)
    world.restore(start)
    assert np.array_equal(again.state(), world.state())
    assert again.rng.integers(1000) == world.rng.integers(1000)
    again.close()


def test_the_mazes_walls_free_cells_and_reachability():
    world = PointMazeWorld("UMaze")
    assert len(world.free) == 7 and len(world.layout) == 25 - 7
    assert world.half_extent == (2.5, 2.5)
    assert world.cell_of(0.0, 0.0) is None  # the U's middle wall
    assert world.reachable((-1.0, 1.0), (-1.0, -1.0))  # round the U
    assert not world.reachable((-1.0, 1.0), (0.0, 0.0))
    occupancy = world.occupancy((1.0, 1.0))
    assert occupancy.shape == (3, 75, 75) and occupancy[1].sum() > 0 and occupancy[2].sum() > 0
    world.close()
    open_maze = PointMazeWorld("Open")
    assert all(open_maze.reachable(open_maze.cell_centre(a), open_maze.cell_centre(b))
               for a in open_maze.free for b in open_maze.free)
    open_maze.close()


@pytest.mark.parametrize("bad, message", [([1.0], "2 finite numbers"), ([np.nan, 0.0], "2 finite numbers")])
def test_bad_actions_and_options_are_named(world, bad, message):
    world.reset(seed=0)
    before = world.state()
    with pytest.raises(ValueError, match=message):
        world.step(bad)
    assert np.array_equal(world.state(), before)
    with pytest.raises(ValueError, match="not in a free cell"):
        world.reset(options={"pose": (0.0, 0.0)})
    with pytest.raises(ValueError, match="unknown reset options"):
        world.reset(options={"goal": (0.0, 0.0)})
    with pytest.raises(ValueError, match="maze must be one of UMaze, Open, Medium, Large"):
        PointMazeWorld("Spiral")
    assert set(MAZES) == {"UMaze", "Open", "Medium", "Large"}


def test_a_snapshot_of_another_world_is_refused(world):
    other = PointMazeWorld("UMaze")
    with pytest.raises(ValueError, match="another PointMazeWorld"):
        world.restore(other.snapshot())
    other.close()


def test_the_game_passes_pettingzoo_s_api_test_in_the_maze_and_replays_from_a_seed():
    from pettingzoo.test import api_test

    from amtc.envs import teacher_student_v0

    game = teacher_student_v0.env(world="point_maze", teacher_steps=15, student_steps=20)
    api_test(game, num_cycles=300)
    assert game.observation_space("teacher_0")["state"].shape == (4,)
    assert game.observation_space("student_0")["state"].shape == (6,)

    assert same_play(play(game, 4), play(game, 4))
    game.close()


def test_the_student_starts_exactly_where_the_teacher_started():
    from amtc.envs import teacher_student_v0

    game = teacher_student_v0.raw_env(world="point_maze", teacher_steps=10, student_steps=5)
    game.reset(seed=2)
    start = game.observe("teacher_0")["state"].copy()
    for _ in range(10):
        game.step(np.array([0.8, -0.3], np.float32))
    assert game.agent_selection == "student_0"
    assert np.array_equal(game.observe("student_0")["state"][:4], start)
    assert game.goal != game.start_position
    game.close()


def test_the_ball_touches_a_wall_only_once_it_reaches_one(world):
    world.reset(options={"pose": (1.0, 1.0)})
    touches = []
    for _ in range(60):
        world.step(np.array([1.0, 0.0]))
        touches.append(world.touching())
    first = touches.index(True)
    assert first > 3 and not any(touches[:first]) and world.position[0] > 1.3
