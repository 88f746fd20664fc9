"""amtc.envs.check: the shipped worlds and docs/world.md's example pass, and each kind of broken
world is caught by the check that names its mistake."""

import dataclasses
import math
import random
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from amtc.envs import worlds
from amtc.envs.check import CHECKS, WorldCheckError, check_world, main
from amtc.envs.layouts import Box
from amtc.envs.worlds import PlanarWorld, WorldSpec

PAGE = Path(__file__).resolve().parent.parent / "docs" / "world.md"


@pytest.fixture(scope="module")
def docs():
    """The page's example world, run as written (it registers ``floor``)."""
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
    code = next(block for block in blocks if "register_world(" in block)
    namespace: dict = {}
    exec(compile(code, str(PAGE), "exec"), namespace)
    yield namespace
    worlds._REGISTERED.pop("floor", None)


def failed(error: WorldCheckError) -> set[str]:
    return {name for name, _ in error.failures}


def test_the_car_passes_every_check():
    report = check_world("car")
    assert report.passed == CHECKS
    assert report.seconds < 10


def test_point_maze_passes_every_check():
    pytest.importorskip("gymnasium_robotics")
    assert check_world("point_maze", seed=3).passed == CHECKS


def test_the_documented_world_passes_by_name_and_by_factory(docs):
    assert check_world("floor").passed == CHECKS
    assert check_world(docs["Floor"], spec=docs["SPEC"], seed=5).passed == CHECKS


def test_the_check_leaves_the_global_generators_as_they_were(docs):
    np.random.seed(7)
    random.seed(7)
    check_world(docs["Floor"], spec=docs["SPEC"])
    assert np.random.random() == np.random.RandomState(7).random()
    assert random.random() == random.Random(7).random()


def test_a_world_built_without_maps_may_draw_none(docs):
    assert check_world(docs["Floor"], spec=docs["SPEC"], maps=False).passed == CHECKS


# A body with a heading, right and wrong ---------------------------------------------------------

HALF = 3.0
TURTLE = WorldSpec(name="turtle", state_low=np.array([-HALF, -HALF, -1, -2, -2], np.float32),
                   state_high=np.array([HALF, HALF, 1, 2, 2], np.float32), action_low=np.array([0, -1], np.float32),
                   action_high=np.ones(2, np.float32), half_extent=(HALF, HALF), observation_bound=(HALF, HALF),
                   heading=2, velocity=(3, 4), pose_free=(), time_step=0.1)


class Turtle(PlanarWorld):
    """Drives forward along its heading and turns: a correct world with a heading."""

    SPEC = TURTLE

    def __init__(self, maps=True, seed=None, spawn_margin=None):
        super().__init__(self.SPEC, maps, seed, spawn_margin)

    def place(self, x, y, heading=0.0):
        self.xy, self.speed, self.heading = np.array([x, y], float), 0.0, math.remainder(heading, 2 * math.pi)
        self.path = [self.position]

    def step(self, action):
        throttle, turn = self.check_action(action)
        self.heading = math.remainder(self.heading + 0.3 * turn, 2 * math.pi)
        self.speed = 0.5 * self.speed + throttle
        self.xy = np.clip(self.xy + 0.1 * self.speed * self._forward(), -HALF + 0.1, HALF - 0.1)
        self.steps += 1
        self.path.append(self.position)
        return self.state()

    def _forward(self):
        return np.array([math.cos(self.heading), math.sin(self.heading)])

    def snapshot(self):
        return self.xy.copy(), self.speed, self.heading, list(self.path), self.steps

    def restore(self, snapshot):
        xy, self.speed, self.heading, path, self.steps = snapshot
        self.xy, self.path = xy.copy(), list(path)

    @property
    def position(self):
        return float(self.xy[0]), float(self.xy[1])

    def state(self):
        return np.array([*self.xy, self.heading / math.pi, *(self.speed * self._forward())], np.float32)


class RadianTurtle(Turtle):
    """Stores its heading in radians. Its rudder keeps the heading within 1 rad, so the value stays in
    the spec's [-1, 1] and PlanarWorld's own range check cannot see the mistake: only comparing
    the state with world.heading / pi can."""

    def place(self, x, y, heading=0.0):
        super().place(x, y, float(np.clip(heading, -1.0, 1.0)))

    def step(self, action):
        state = super().step(action)
        self.heading = float(np.clip(self.heading, -1.0, 1.0))
        return state

    def state(self):
        return np.array([*self.xy, self.heading, *(self.speed * self._forward())], np.float32)


def test_a_world_with_a_heading_passes():
    assert check_world(Turtle, spec=TURTLE).passed == CHECKS


def test_a_heading_in_radians_is_caught_and_called_so():
    with pytest.raises(WorldCheckError) as caught:
        check_world(RadianTurtle, spec=TURTLE)
    assert failed(caught.value) == {"heading"}
    assert "radians" in dict(caught.value.failures)["heading"]


# Broken versions of the documented world -----------------------------------------------------------

def broken_floors(floor):
    """Each a small mistake in docs/world.md's Floor, with the check that must name it."""

    class ForgetsVelocity(floor):
        def snapshot(self):
            return self.xy.copy(), list(self.path), self.steps

        def restore(self, snapshot):
            xy, path, self.steps = snapshot
            self.xy, self.path = xy.copy(), list(path)

    class GlobalRandomStart(floor):
        def reset(self, seed=None, options=None):
            self.place(*np.random.uniform(-2, 2, 2))
            self.steps = 0

    class UnseededStart(floor):
        def reset(self, seed=None, options=None):
            self.rng = np.random.default_rng()
            self.place(*self.sample_free_point(self.spawn_margin))
            self.steps = 0

    class TakesNan(floor):
        def step(self, action):
            self.velocity = self.velocity + 0.1 * np.clip(np.asarray(action, float), -1, 1)
            self.xy = self.xy + 0.1 * self.velocity
            self.steps += 1
            self.path.append(self.position)
            return self.state()

    class DoubleState(floor):
        def state(self):
            return np.array([*self.xy, *self.velocity])

    class ShortState(floor):
        def state(self):
            return np.array([*self.xy, self.velocity[0]], np.float32)

    class StartsInBox(floor):
        layout = (Box(0.0, 0.0, 3.0, 3.0),)

        def sample_free_point(self, margin, rng=None):
            rng = self.rng if rng is None else rng
            return tuple(float(v) for v in rng.uniform(-2.5, 2.5, 2))

    return {"forgets_velocity": (ForgetsVelocity, "restore"), "global_random_start": (GlobalRandomStart, "seeding"),
            "unseeded_start": (UnseededStart, "seeding"), "takes_nan": (TakesNan, "actions"),
            "double_state": (DoubleState, "state"), "short_state": (ShortState, "state"),
            "starts_in_box": (StartsInBox, "starts")}


@pytest.mark.parametrize("mistake", ["forgets_velocity", "global_random_start", "unseeded_start", "takes_nan",
                                     "double_state", "short_state", "starts_in_box"])
def test_a_broken_world_is_caught_by_the_check_that_names_its_mistake(docs, mistake):
    world, check = broken_floors(docs["Floor"])[mistake]
    with pytest.raises(WorldCheckError) as caught:
        check_world(world, spec=docs["SPEC"])
    error = caught.value
    assert check in failed(error), str(error)
    lines = str(error).splitlines()
    assert len(lines) == 1 + len(error.failures)
    assert all(line.startswith(f"{name}: ") for line, (name, _) in zip(lines[1:], error.failures))
    assert set(error.passed) | failed(error) == set(CHECKS)


def test_a_forgotten_velocity_is_reported_with_the_step_and_the_fix(docs):
    world, _ = broken_floors(docs["Floor"])["forgets_velocity"]
    with pytest.raises(WorldCheckError) as caught:
        check_world(world, spec=docs["SPEC"])
    message = dict(caught.value.failures)["restore"]
    assert "entries [2, 3]" in message and "max difference" in message and "whole physical state" in message


def test_a_world_that_cannot_be_built_fails_the_build_check(docs):
    def broken(maps, seed, spawn_margin):
        raise RuntimeError("no simulator")

    with pytest.raises(WorldCheckError, match="build: building the world raised RuntimeError: no simulator"):
        check_world(broken, spec=docs["SPEC"])


def test_an_inconsistent_spec_is_caught(docs):
    spec = dataclasses.replace(docs["SPEC"], observation_bound=(1.0, 1.0), time_step=0.0)
    with pytest.raises(WorldCheckError) as caught:
        check_world(docs["Floor"], spec=spec)
    assert "spec" in failed(caught.value)
    assert "observation_bound" in dict(caught.value.failures)["spec"]


def test_a_factory_needs_its_spec_and_a_name_must_be_known(docs):
    with pytest.raises(ValueError, match="spec="):
        check_world(docs["Floor"])
    with pytest.raises(ValueError, match="no_such_world"):
        check_world("no_such_world")


# The command line ----------------------------------------------------------------------------------

def test_the_command_line_passes_the_car_and_prints_each_check(capsys):
    assert main(["car", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    for check in CHECKS:
        assert re.search(rf"^ok +{check}: ", out, flags=re.M), out
    assert "passed all" in out


def test_the_command_line_refuses_an_unknown_world_in_one_line(capsys):
    assert main(["no_such_world"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert len(captured.err.splitlines()) == 1 and captured.err.startswith("error: ")


def test_the_command_line_reports_a_failing_world_and_exits_1(docs, capsys):
    world, _ = broken_floors(docs["Floor"])["takes_nan"]
    worlds.register_world("nan_floor", world, docs["SPEC"])
    try:
        assert main(["nan_floor"]) == 1
    finally:
        worlds._REGISTERED.pop("nan_floor", None)
    out = capsys.readouterr().out
    assert re.search(r"^FAIL +actions: step\(NaN\) was accepted", out, flags=re.M), out
    assert re.search(r"^ok +restore: ", out, flags=re.M)


WORLD_FILE = '''
import numpy as np
from amtc.envs.worlds import PlanarWorld, WorldSpec, register_world

SPEC = WorldSpec(name="pad", state_low=np.full(4, -2, np.float32), state_high=np.full(4, 2, np.float32),
                 action_low=np.full(2, -1, np.float32), action_high=np.ones(2, np.float32), half_extent=(2.0, 2.0),
                 observation_bound=(2.0, 2.0), heading=None, velocity=(2, 3), pose_free=(), time_step=0.1)


class Pad(PlanarWorld):
    def __init__(self, maps=True, seed=None, spawn_margin=None):
        super().__init__(SPEC, maps, seed, spawn_margin)

    def place(self, x, y, heading=0.0):
        self.xy, self.velocity, self.path = np.array([x, y]), np.zeros(2), [(float(x), float(y))]

    def step(self, action):
        self.velocity = np.clip(self.velocity + 0.1 * self.check_action(action), -2, 2)
        self.xy = np.clip(self.xy + 0.1 * self.velocity, -1.9, 1.9)
        self.steps += 1
        self.path.append(self.position)

    def snapshot(self):
        return self.xy.copy(), self.velocity.copy(), list(self.path), self.steps

    def restore(self, snapshot):
        xy, velocity, path, self.steps = snapshot
        self.xy, self.velocity, self.path = xy.copy(), velocity.copy(), list(path)

    @property
    def position(self):
        return float(self.xy[0]), float(self.xy[1])

    def state(self):
        return np.array([*self.xy, *self.velocity], np.float32)


register_world("pad", Pad, SPEC)
'''


def test_the_command_line_imports_the_module_that_registers_the_world(tmp_path, capsys):
    path = tmp_path / "check_pad_world.py"
    path.write_text(WORLD_FILE)
    try:
        assert main(["pad", "--import", str(path)]) == 0
    finally:
        worlds._REGISTERED.pop("pad", None)
        getattr(worlds, "_SOURCES", {}).pop("pad", None)
        sys.modules.pop("check_pad_world", None)
    assert "the pad world passed all" in capsys.readouterr().out


def test_the_command_line_refuses_a_module_that_cannot_be_imported(capsys):
    assert main(["car", "--import", "no_such_module_of_worlds"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and "no_such_module_of_worlds" in err
