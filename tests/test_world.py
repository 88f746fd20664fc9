import math

import numpy as np
import pybullet as p
import pytest

from amtc.envs import raster
from amtc.envs.layouts import ARENA_HALF, Box, RandomLayout, clearance, racetrack, sample_free_point
from amtc.envs.world import CarWorld


def random_actions(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform([0.0, -0.6], [1.0, 0.6], size=(n, 2))


def rollout(world, actions):
    states, maps = [], []
    for action in actions:
        world.step(action)
        states.append(world.state())
        maps.append(world.occupancy(goal=(1.0, 2.0)))
    return np.stack(states), np.stack(maps)


@pytest.fixture
def world():
    w = CarWorld(seed=0)
    yield w
    w.close()


def test_same_seed_same_observations_other_seed_differs():
    actions = random_actions(120)
    a, b, c = CarWorld(), CarWorld(), CarWorld()
    a.reset(seed=7)
    b.reset(seed=7)
    c.reset(seed=8)
    states_a, maps_a = rollout(a, actions)
    states_b, maps_b = rollout(b, actions)
    states_c, _ = rollout(c, actions)
    assert np.array_equal(states_a, states_b)
    assert np.array_equal(maps_a, maps_b)
    assert not np.array_equal(states_a, states_c)
    for w in (a, b, c):
        w.close()


def test_reset_with_same_seed_replays_in_the_same_world(world):
    actions = random_actions(80)
    world.reset(seed=3)
    first, _ = rollout(world, actions)
    rollout(world, random_actions(50, seed=1))
    world.reset(seed=3)
    second, _ = rollout(world, actions)
    assert np.array_equal(first, second)


def test_snapshot_restore_replays_bit_identically(world):
    world.reset(seed=1)
    rollout(world, random_actions(30, seed=5))
    snap = world.snapshot()
    state_at_snap = world.state()
    actions = random_actions(150, seed=2)
    first_states, first_maps = rollout(world, actions)
    world.restore(snap)
    assert np.array_equal(world.state(), state_at_snap)
    second_states, second_maps = rollout(world, actions)
    assert np.array_equal(first_states, second_states)
    assert np.array_equal(first_maps, second_maps)


def test_restore_after_reset_to_another_layout_brings_back_layout_and_state(world):
    world.reset(seed=1)
    snap = world.snapshot()
    layout, state = world.layout, world.state()
    world.reset(seed=2)
    assert world.layout != layout
    world.restore(snap)
    assert world.layout == layout
    assert np.array_equal(world.state(), state)
    assert np.array_equal(world.occupancy()[1], raster.obstacle_map(layout))


def test_snapshot_from_another_world_is_refused(world):
    other = CarWorld(seed=1)
    with pytest.raises(ValueError, match="another world"):
        world.restore(other.snapshot())
    other.close()


def test_car_starts_at_rest_on_the_floor(world):
    for seed in range(5):
        world.reset(seed=seed)
        state = world.state()
        assert np.allclose(state[5:7], 0.0)
        assert abs(state[2]) < 1e-3 and abs(state[3]) < 1e-3
        x, y = world.position
        assert clearance(world.layout, x, y) >= world.spawn_margin
        for _ in range(10):
            world.step([0.0, 0.0])
        assert math.hypot(*(np.array(world.position) - (x, y))) < 1e-3


def test_occupancy_walls_and_known_box():
    box = Box(4.0, -3.0, 2.0, 2.0)
    world = CarWorld(layout=[box], seed=0)
    world.reset(options={"pose": (-5.0, 5.0, 0.0)})
    obstacles = world.occupancy()[1]
    assert obstacles.shape == (75, 75) and obstacles.dtype == np.uint8
    # Wall band: pixels whose cells reach beyond |x| or |y| = 11 m.
    assert obstacles[0].all() and obstacles[-1].all() and obstacles[:, 0].all() and obstacles[:, -1].all()
    row, column = raster.pixel_of(0.0, 0.0)
    assert obstacles[row, column] == 0
    # Every pixel whose centre lies in the box is marked; pixels 0.5 m clear of it are not.
    for r in range(75):
        for c in range(75):
            x, y = raster.CENTRES[c], raster.CENTRES[::-1][r]
            inside_arena = max(abs(x), abs(y)) < ARENA_HALF - raster.PIXEL_SIZE
            if box.distance(x, y) == 0:
                assert obstacles[r, c] == 1
            elif inside_arena and box.distance(x, y) > raster.PIXEL_SIZE:
                assert obstacles[r, c] == 0
    world.close()


def test_occupancy_car_is_where_the_state_says():
    world = CarWorld(layout="empty", seed=0)
    for pose in [(-5.0, 5.0, 0.0), (3.3, -7.1, 2.0), (9.5, 9.5, -1.0)]:
        world.reset(options={"pose": pose})
        world.step([1.0, 0.3])
        x, y = world.state()[:2]
        car = world.occupancy()[0]
        row, column = raster.pixel_of(x, y)
        assert car[row, column] == 1
        rows, columns = np.nonzero(car)
        xs, ys = raster.CENTRES[columns], raster.CENTRES[::-1][rows]
        assert np.hypot(xs - x, ys - y).max() < 0.8
        assert 2 <= car.sum() <= 12
    world.close()


def test_goal_disc_is_drawn(world):
    goal = (2.0, -1.0)
    channel = world.occupancy(goal=goal)[2]
    rows, columns = np.nonzero(channel)
    xs, ys = raster.CENTRES[columns], raster.CENTRES[::-1][rows]
    assert np.hypot(xs - goal[0], ys - goal[1]).max() <= 1.0 + 1e-9
    assert channel.sum() >= 25


def test_free_space_sampling_never_inside_obstacles():
    rng = np.random.default_rng(0)
    sampler = RandomLayout()
    for _ in range(50):
        layout = sampler.sample(rng)
        assert len(layout) == 5
        for i, a in enumerate(layout):
            assert a.wall_gap() >= sampler.gap - 1e-9
            for b in layout[i + 1:]:
                assert a.gap_to(b) >= sampler.gap - 1e-9
        for _ in range(20):
            x, y = sample_free_point(layout, rng, 1.0)
            assert clearance(layout, x, y) >= 1.0
            assert all(box.distance(x, y) > 0 for box in layout)
    track = racetrack()
    for _ in range(200):
        x, y = sample_free_point(track, rng, 0.5)
        assert not (abs(x) < 5 and abs(y) < 5)


@pytest.mark.parametrize(
    "action, message",
    [
        ([np.nan, 0.0], "finite"),
        ([0.5, np.inf], "finite"),
        ([0.5], "shape"),
        ([[0.5, 0.1]], "shape"),
        ("fast", "real numbers"),
        (["1", "0"], "real numbers"),
        ([0.5 + 1j, 0.0], "real numbers"),
        ([True, False], "real numbers"),
        ([0.5, None], "real numbers"),
    ],
)
def test_bad_actions_raise_and_change_nothing(world, action, message):
    before = world.state()
    steps = world.steps
    with pytest.raises(ValueError, match=message):
        world.step(action)
    assert np.array_equal(world.state(), before)
    assert world.steps == steps


def test_out_of_box_actions_are_clipped(world):
    world.reset(seed=4)
    snap = world.snapshot()
    assert np.array_equal(world.step([5.0, -3.0]), np.array([1.0, -0.6], np.float32))
    clipped = world.state()
    world.restore(snap)
    world.step([1.0, -0.6])
    assert np.array_equal(world.state(), clipped)


def test_two_worlds_in_one_process_do_not_interfere():
    actions = random_actions(100)
    alone = CarWorld(seed=0)
    alone.reset(seed=11)
    expected, _ = rollout(alone, actions)
    alone.close()
    a, b = CarWorld(seed=0), CarWorld(layout="racetrack", seed=0)
    a.reset(seed=11)
    b.reset(seed=12)
    states = []
    for action, other in zip(actions, random_actions(100, seed=9)):
        b.step(other)
        a.step(action)
        states.append(a.state())
    assert np.array_equal(np.stack(states), expected)
    a.close()
    b.close()


def test_bad_options_and_arguments_are_named(world):
    with pytest.raises(ValueError, match="unknown reset options"):
        world.reset(options={"gaol": (1, 2)})
    with pytest.raises(ValueError, match="free space"):
        world.reset(options={"pose": (20.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match="layout"):
        CarWorld(layout="mountains")
    with pytest.raises(ValueError, match="outside the arena"):
        CarWorld(layout=[(10.5, 0.0)])


def test_close_is_idempotent_and_closed_world_refuses_steps():
    world = CarWorld(seed=0)
    world.close()
    world.close()
    with pytest.raises(RuntimeError, match="closed"):
        world.step([0.0, 0.0])


def test_render_shows_the_arena(world):
    world.reset(seed=0)
    for _ in range(30):
        world.step([1.0, 0.2])
    image = world.render(goal=(0.0, 0.0))
    assert image.shape == (480, 480, 3) and image.dtype == np.uint8
    assert len(np.unique(image.reshape(-1, 3), axis=0)) >= 5


def test_goal_channel_follows_the_goal_and_radius(world):
    first = world.occupancy(goal=(2.0, -1.0))[2]
    moved = world.occupancy(goal=(-4.0, 3.0))[2]
    wider = world.occupancy(goal=(-4.0, 3.0), goal_radius=2.0)[2]
    again = world.occupancy(goal=(2.0, -1.0))[2]
    assert not np.array_equal(first, moved)
    assert wider.sum() > moved.sum()
    assert np.array_equal(first, again)
    again[:] = 0
    assert np.array_equal(world.occupancy(goal=(2.0, -1.0))[2], first)


def test_body_count_stays_bounded_when_layouts_vary_box_sizes():
    world = CarWorld(layout="empty", seed=0)
    rng = np.random.default_rng(0)
    counts = []
    for _ in range(300):
        side = float(rng.uniform(0.5, 3.0))
        world.reset(options={"layout": [Box(5.0, 5.0, side, side), Box(-5.0, -5.0, 1.0, side)]})
        counts.append(p.getNumBodies(physicsClientId=world.client))
    fixed = [Box(5.0, 5.0, 2.5, 2.5)]
    world.reset(seed=3, options={"layout": fixed})
    snap = world.snapshot()
    first = [world.step(action) is not None and world.state() for action in random_actions(20)]
    world.restore(snap)
    again = [world.step(action) is not None and world.state() for action in random_actions(20)]
    world.close()
    assert max(counts) <= 7 + 2 + 32  # plane, walls and car; this layout; the spare bodies
    assert np.array_equal(np.stack(first), np.stack(again))


def test_a_damaged_physics_state_is_refused_before_pybullet_reads_it(world):
    world.reset(seed=1)
    for action in random_actions(5):
        world.step(action)
    state = world.state_dict()
    before = world.state()
    damaged = bytearray(state["physics"]["bytes"])
    damaged[len(damaged) // 2] ^= 0xFF
    other = CarWorld(seed=0)
    other_before = other.state()
    with pytest.raises(ValueError, match="damaged"):
        other.load_state_dict({**state, "physics": {**state["physics"], "bytes": bytes(damaged)}})
    assert np.array_equal(other.state(), other_before)
    other.load_state_dict(state)
    assert np.array_equal(other.state(), before)
    other.close()


@pytest.mark.parametrize("seed", [-1, 1.5, True, "7"])
def test_a_bad_seed_is_a_clear_error(world, seed):
    with pytest.raises(ValueError, match="seed must be None or a non-negative integer"):
        world.reset(seed=seed)


def test_touching_is_true_only_once_the_car_drives_into_a_box():
    world = CarWorld(layout=[(3.0, 0.0, 2.0, 2.0)], seed=0)
    world.reset(options={"pose": (0.0, 0.0, 0.0)})
    touches = []
    for _ in range(60):
        world.step(np.array([1.0, 0.0], np.float32))
        touches.append(world.touching())
    first = touches.index(True)
    assert first > 5 and not any(touches[:first])
    world.reset(options={"pose": (0.0, -6.0, 0.0)})
    for _ in range(30):
        world.step(np.array([1.0, 0.0], np.float32))
        assert not world.touching()
    world.close()


def test_the_worlds_interface_draws_maps_of_the_rasters_size():
    from amtc.envs import worlds

    assert worlds.MAP_PIXELS == raster.MAP_PIXELS
