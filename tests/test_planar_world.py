"""PlanarWorld, the base of a world of one's own: maps on the world's own extent (the car's raster
kept to the bit), random start headings, the heading's units checked, the heading drawn, and the
docs that describe them."""

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from amtc.envs import raster
from amtc.envs.layouts import ARENA_HALF, MAP_HALF, Box, RandomLayout, racetrack
from amtc.envs.worlds import PlanarWorld, WorldSpec, body_maps, body_picture

PAGE = Path(__file__).resolve().parent.parent / "docs" / "world.md"


# The car's raster as it was written before Raster existed: the oracle its maps must match. ----

N = 75
OLD_PIXEL = 2 * MAP_HALF / N
OLD_CENTRES = -MAP_HALF + (np.arange(N) + 0.5) * OLD_PIXEL


def old_pixel_of(x, y):
    column = int(math.floor((x + MAP_HALF) / OLD_PIXEL))
    row = int(math.floor((MAP_HALF - y) / OLD_PIXEL))
    return min(max(row, 0), N - 1), min(max(column, 0), N - 1)


def old_cell_span(low, high):
    first = math.floor((low + MAP_HALF) / OLD_PIXEL + 1e-9)
    last = math.ceil((high + MAP_HALF) / OLD_PIXEL - 1e-9)
    return slice(max(first, 0), min(last, N))


def old_obstacle_map(layout):
    grid = np.zeros((N, N), dtype=np.uint8)
    wall = old_cell_span(-MAP_HALF, -ARENA_HALF).stop
    grid[:wall, :] = 1
    grid[-wall:, :] = 1
    grid[:, :wall] = 1
    grid[:, -wall:] = 1
    for box in layout:
        half_x, half_y = box.half
        grid[old_cell_span(-(box.y + half_y), -(box.y - half_y)), old_cell_span(box.x - half_x, box.x + half_x)] = 1
    return grid


def old_draw_disc(grid, x, y, radius):
    row, column = old_pixel_of(x, y)
    reach = int(math.ceil(radius / OLD_PIXEL)) + 1
    rows = slice(max(row - reach, 0), min(row + reach + 1, N))
    columns = slice(max(column - reach, 0), min(column + reach + 1, N))
    dx = OLD_CENTRES[columns][None, :] - x
    dy = OLD_CENTRES[::-1][rows][:, None] - y
    grid[rows, columns] |= (dx * dx + dy * dy <= radius * radius).astype(np.uint8)
    grid[row, column] = 1


def old_segment_crosses(grid, start, goal):
    (x0, y0), (x1, y1) = (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))
    samples = max(2, math.ceil(4 * math.hypot(x1 - x0, y1 - y0) / OLD_PIXEL) + 1)
    return any(grid[old_pixel_of(x0 + t * (x1 - x0), y0 + t * (y1 - y0))] for t in np.linspace(0.0, 1.0, samples))


def car_layouts():
    rng = np.random.default_rng(20240611)
    sampler = RandomLayout()
    edge = (Box(10.0, 0.0, 2.0, 2.0), Box(-10.3, 10.3, 1.4, 1.4), Box(0.0, -10.5, 21.0, 1.0))
    return [sampler.sample(rng) for _ in range(300)] + [racetrack(), (), edge]


def test_the_car_s_maps_are_bit_identical_to_the_formulas_its_runs_were_trained_on():
    car = raster.Raster(MAP_HALF)
    assert car == raster.CAR
    assert raster.PIXEL_SIZE == OLD_PIXEL == car.pixel_size
    assert np.array_equal(raster.CENTRES, OLD_CENTRES) and np.array_equal(car.centres, OLD_CENTRES)
    layouts = car_layouts()
    for layout in layouts:
        expected = old_obstacle_map(layout)
        assert np.array_equal(raster.obstacle_map(layout), expected)
        assert np.array_equal(car.obstacle_map(layout, (ARENA_HALF, ARENA_HALF)), expected)
    rng = np.random.default_rng(7)
    points = np.concatenate([rng.uniform(-13, 13, (3000, 2)), OLD_CENTRES[rng.integers(0, N, (200, 2))],
                             -MAP_HALF + OLD_PIXEL * rng.integers(0, N + 1, (200, 2))])
    for x, y in points:
        assert raster.pixel_of(x, y) == car.pixel_of(x, y) == old_pixel_of(x, y)
    for (x, y), radius in zip(points[:1500], rng.uniform(0.02, 3.0, 1500)):
        expected, ours, generic = (np.zeros((N, N), np.uint8) for _ in range(3))
        old_draw_disc(expected, x, y, radius)
        raster.draw_disc(ours, x, y, radius)
        car.draw_disc(generic, x, y, radius)
        assert np.array_equal(ours, expected) and np.array_equal(generic, expected)
    for i in range(0, 1000, 2):
        grid = old_obstacle_map(layouts[i % len(layouts)])
        assert raster.segment_crosses(grid, points[i], points[i + 1]) == old_segment_crosses(grid, points[i],
                                                                                            points[i + 1])


def test_body_maps_default_to_the_car_s_raster_as_point_maze_calls_them():
    layout = car_layouts()[0]
    obstacles = raster.obstacle_map(layout)
    maps = body_maps((1.3, -2.2), 0.1, obstacles, (4.0, 5.5), 0.45, True)
    body, goal = np.zeros((N, N), np.uint8), np.zeros((N, N), np.uint8)
    old_draw_disc(body, 1.3, -2.2, 0.1)
    old_draw_disc(goal, 4.0, 5.5, 0.45)
    assert np.array_equal(maps, np.stack([body, old_obstacle_map(layout), goal]))
    assert not body_maps((1.3, -2.2), 0.1, obstacles, None, 1.0, False).any()


# A unicycle in a walled 10 x 10 m arena, the user's world. -------------------------------------


class Unicycle(PlanarWorld):
    """Drives forward at ``v`` and turns at ``w`` (rad/s); state [x, y, heading / pi]."""

    radians = False
    """The trap: a state that gives the heading in radians."""

    def __init__(self, spec=None, seed=None, layout=(), map_half=None):
        self.layout = layout
        spec = UNICYCLE if spec is None else spec
        super().__init__(spec if map_half is None else dataclasses.replace(spec, map_half=map_half), True, seed)

    def place(self, x, y, heading=0.0):
        self.xy, self.heading, self.path = np.array([x, y], float), float(heading), [(float(x), float(y))]

    def step(self, action):
        v, w = self.check_action(action)
        self.heading = (self.heading + 0.1 * w + math.pi) % (2 * math.pi) - math.pi
        self.xy = np.clip(self.xy + 0.1 * v * np.array([math.cos(self.heading), math.sin(self.heading)]), -4.9, 4.9)
        self.steps += 1
        self.path.append(self.position)
        return self.state()

    def snapshot(self):
        return self.xy.copy(), self.heading, list(self.path), self.steps

    def restore(self, snapshot):
        xy, self.heading, path, self.steps = snapshot
        self.xy, self.path = xy.copy(), list(path)

    @property
    def position(self):
        return float(self.xy[0]), float(self.xy[1])

    def state(self):
        return np.array([*self.xy, self.heading if self.radians else self.heading / math.pi], np.float32)


def spec(half=(5.0, 5.0), heading=2):
    return WorldSpec(name="unicycle", state_low=np.array([-half[0], -half[1], -1], np.float32),
                     state_high=np.array([half[0], half[1], 1], np.float32), action_low=np.array([0, -1], np.float32),
                     action_high=np.array([1, 1], np.float32), half_extent=half, observation_bound=half,
                     heading=heading, velocity=(0, 1), pose_free=(), time_step=0.1)


UNICYCLE = spec()
NO_HEADING = spec(heading=None)


def centres(world):
    """(x, y) of every pixel centre of the world's maps, [row, column]."""
    xs = np.broadcast_to(world.raster.centres[None, :], (N, N))
    ys = np.broadcast_to(world.raster.centres[::-1][:, None], (N, N))
    return xs, ys


def test_the_maps_cover_the_world_s_own_extent_with_its_walls_and_boxes():
    box = Box(2.0, -1.5, 1.0, 2.0)
    world = Unicycle(seed=0, layout=(box,))
    assert world.raster.half == pytest.approx(5.0 * 75 / 73)
    obstacles = world.occupancy()[1]
    assert obstacles[0].all() and obstacles[-1].all() and obstacles[:, 0].all() and obstacles[:, -1].all()
    xs, ys = centres(world)
    free = (np.abs(xs) < 5.0) & (np.abs(ys) < 5.0)
    assert free.sum() == 73 * 73, "the 10 m arena spans 73 of the 75 pixels"
    in_box = np.vectorize(box.distance)(xs, ys) == 0
    assert obstacles[in_box].all() and in_box.any()
    clear = free & (np.vectorize(box.distance)(xs, ys) > world.raster.pixel_size)
    assert not obstacles[clear].any()

    world.reset(options={"pose": (-3.0, 4.0, 0.5)})
    maps = world.occupancy(goal=(1.0, 3.5), goal_radius=0.5)
    assert maps.shape == (3, 75, 75)
    assert maps[0][world.raster.pixel_of(-3.0, 4.0)] == 1 and maps[0].sum() <= 9
    goal = maps[2].astype(bool)
    assert np.hypot(xs[goal] - 1.0, ys[goal] - 3.5).max() <= 0.5 + 1e-9
    assert goal.sum() >= math.pi * (0.5 / world.raster.pixel_size) ** 2 * 0.8


def test_a_rectangular_world_s_walls_follow_its_shorter_side():
    world = Unicycle(spec=spec(half=(5.0, 3.0)), seed=0)
    obstacles = world.occupancy()[1]
    xs, ys = centres(world)
    pixel = world.raster.pixel_size
    assert obstacles[(np.abs(ys) > 3.0 + pixel / 2) | (np.abs(xs) > 5.0 + pixel / 2)].all()
    assert not obstacles[(np.abs(ys) < 3.0 - pixel / 2) & (np.abs(xs) < 5.0 - pixel / 2)].any()


def test_map_half_puts_the_maps_on_another_square():
    world = Unicycle(seed=0, map_half=MAP_HALF)
    assert world.raster == raster.CAR
    obstacles = world.occupancy()[1]
    assert obstacles[raster.pixel_of(5.2, 0.0)] == 1 and obstacles[raster.pixel_of(4.7, 0.0)] == 0


def test_a_body_with_a_heading_starts_at_a_random_heading_drawn_after_its_position():
    headings = []
    for seed in range(40):
        world = Unicycle(seed=seed)
        draws = np.random.default_rng(seed)
        x, y = (draws.uniform(-5.0 + 0.3, 5.0 - 0.3) for _ in range(2))
        assert world.position == (x, y)
        assert world.heading == draws.uniform(-math.pi, math.pi)
        assert world.rng.bit_generator.state == draws.bit_generator.state
        world.reset(seed=seed)
        assert world.heading == headings.append(world.heading) or headings[-1]
        assert -1.0 <= world.state()[2] <= 1.0
    assert all(-math.pi <= h < math.pi for h in headings) and np.std(headings) > 1.0
    world.reset(seed=3, options={"pose": (1.0, 2.0, 0.25)})
    assert (world.position, world.heading) == ((1.0, 2.0), 0.25)
    world.reset(seed=3, options={"pose": (1.0, 2.0)})
    assert world.position == (1.0, 2.0) and world.heading == np.random.default_rng(3).uniform(-math.pi, math.pi)


def test_a_body_without_a_heading_draws_the_same_starts_as_before():
    for seed in range(20):
        world = Unicycle(spec=NO_HEADING, seed=seed)
        draws = np.random.default_rng(seed)
        assert world.position == tuple(draws.uniform(-5.0 + 0.3, 5.0 - 0.3) for _ in range(2))
        assert world.heading == 0.0 and world.rng.bit_generator.state == draws.bit_generator.state


def test_the_documented_floor_starts_where_it_always_did():
    from amtc.envs import worlds

    code = next(block for block in re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
                if "register_world(" in block)
    namespace: dict = {}
    try:
        exec(compile(code, str(PAGE), "exec"), namespace)
        floor = namespace["Floor"](seed=5)
        for seed in (5, 6, 7):
            floor.reset(seed=seed)
            draws = np.random.default_rng(seed)
            assert floor.position == tuple(draws.uniform(-3.0 + 0.3, 3.0 - 0.3) for _ in range(2))
            assert floor.rng.bit_generator.state == draws.bit_generator.state
    finally:
        worlds._REGISTERED.pop("floor", None)


def test_a_heading_in_radians_is_refused_naming_the_fix():
    world = Unicycle(seed=0)
    world.radians = True
    message = r"state\(\)\[2\] must be heading / pi in \[-1, 1\], got 2.7: divide the heading in radians by pi"
    with pytest.raises(ValueError, match=message):
        world.reset(options={"pose": (0.0, 0.0, 2.7)})

    world.reset(options={"pose": (0.0, 0.0, 0.85)})  # within [-1, 1] even in radians: caught once it turns
    with pytest.raises(ValueError, match="divide the heading in radians by pi"):
        for _ in range(5):
            before = world.snapshot()
            world.step([0.0, 1.0])
    assert world.heading == before[1] and world.steps == before[3], "refused before anything changed"

    class Radians(Unicycle):
        radians = True

    seed = next(s for s in range(20) if abs(Unicycle(seed=s).heading) > 1.0)
    with pytest.raises(ValueError, match="divide the heading in radians by pi"):
        Radians(seed=seed)


def test_a_heading_over_pi_wraps_and_passes_the_check():
    world = Unicycle(seed=1)
    for _ in range(200):
        state = world.step([0.5, 1.0])
        assert -1.0 <= state[2] <= 1.0


def white(picture, world, x, y):
    from amtc.envs.rendering import to_pixels

    column, row = to_pixels(x, y, max(world.spec.half_extent))
    return tuple(picture[int(row), int(column)]) == (255, 255, 255)


def test_the_picture_marks_the_body_s_heading():
    world = Unicycle(seed=0)
    reach = 0.6 * world.BODY_RADIUS * 2.5  # within the disc as drawn (2.5 times life size)
    world.reset(options={"pose": (1.0, -1.0, 0.0)})
    east = world.render()
    assert white(east, world, 1.0 + reach, -1.0) and not white(east, world, 1.0, -1.0 + reach)
    world.reset(options={"pose": (1.0, -1.0, math.pi / 2)})
    north = world.render()
    assert white(north, world, 1.0, -1.0 + reach) and not white(north, world, 1.0 + reach, -1.0)

    plain = Unicycle(spec=NO_HEADING, seed=0)
    picture = plain.render()
    assert not (picture == 255).all(axis=-1).any(), "a body without a heading is drawn as before"
    assert np.array_equal(picture, body_picture((), plain.position, plain.BODY_RADIUS, (5.0, 5.0), plain.path))


# The docs ---------------------------------------------------------------------------------------


def test_world_md_counts_the_methods_its_example_defines():
    text = PAGE.read_text()
    words = {"four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8}
    said = re.search(r"a world is its spec and (\w+) methods", text)
    code = next(block for block in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "register_world(" in block)
    defined = [name for name in re.findall(r"^    def (\w+)", code, flags=re.M) if name != "__init__"]
    assert said and words[said.group(1)] == len(defined), (said and said.group(1), defined)


def test_the_spec_s_fields_are_documented():
    doc = " ".join(WorldSpec.__doc__.split())
    section = " ".join(PAGE.read_text().split("## Bringing your own world")[1].split("# The car world")[0].split())
    for name in ("half_extent", "observation_bound", "heading", "velocity", "pose_free", "time_step"):
        assert f"``{name}``" in doc and f"`{name}`" in section, name
    assert "world frame" in doc and "world frame" in section
    assert "heading / pi" in doc and "at least ``half_extent``" in doc
