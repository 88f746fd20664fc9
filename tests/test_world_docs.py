"""docs/world.md's world of one's own, run as the page writes it: a third world through the game,
the student alone and the trainer's pieces."""

import re
from pathlib import Path

import numpy as np
import pytest
from game_replay import play, same_play
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test

from amtc.envs import worlds

PAGE = Path(__file__).resolve().parent.parent / "docs" / "world.md"


@pytest.fixture(scope="module")
def example():
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
    code = next(block for block in blocks if "register_world(" in block)
    assert len(code.strip().splitlines()) < 60, "the page promises an example under 60 lines"
    namespace: dict = {}
    exec(compile(code, str(PAGE), "exec"), namespace)
    yield namespace
    worlds._REGISTERED.pop("floor", None)


def test_the_documented_world_passes_pettingzoo_s_api_test_and_replays_from_a_seed(example):
    game = example["game"]
    api_test(game, num_cycles=300)
    assert game.observation_space("student_0")["state"].shape == (6,)

    assert same_play(play(game, 2, turns=150), play(game, 2, turns=150))


def test_the_documented_world_restores_exactly_and_serves_the_student_alone(example):
    from amtc.envs.goal_reaching import GoalReachingEnv

    world = example["Floor"](seed=0)
    start = world.snapshot()
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 2))
    first = [world.step(a).copy() for a in actions]
    world.restore(start)
    assert all(np.array_equal(a, world.step(b)) for a, b in zip(first, actions))
    env = GoalReachingEnv(world="floor", max_steps=30, success_radius=0.3, goal_distance=(1.0, 3.0))
    check_env(env, skip_render_check=True)
    observation, _ = env.reset(seed=3)
    assert 1.0 <= np.hypot(*(observation["state"][4:] - observation["state"][:2])) <= 3.0
    env.close()


@pytest.mark.parametrize("target", ["policy", "trace"])
def test_the_student_clones_its_teachers_in_the_documented_world(example, tmp_path, target):
    """The teachers' view of a student row is the world's state (4 entries here, not the car's 7):
    trained past the first updates with each BC target."""
    import csv

    from amtc.experiment.train import train
    from amtc.runs.config import load_config

    config = load_config("smoke", ["game.world=floor", "game.success_radius=0.3", "network.car_frame=false",
                                   "eval.racetrack_goals=0", "eval.test_racetrack_goals=0", "eval.hard_goals=0",
                                   f"bc.target={target}", "bc.weight=1.0", "episodes=4"])
    out, finished = train(config, tmp_path / "floor")
    with open(out / "metrics.csv", newline="") as file:
        rows = list(csv.DictReader(file))
    assert finished and int(rows[-1]["gradient_steps"]) > 0
    assert any(row["loss_bc"] not in ("", "nan") and float(row["loss_bc"]) > 0 for row in rows), rows


def test_a_run_trains_in_the_documented_world(example, tmp_path):
    from amtc.experiment.train import train
    from amtc.runs.config import load_config

    config = load_config("smoke", ["game.world=floor", "game.success_radius=0.3", "network.car_frame=false",
                                   "eval.racetrack_goals=0", "eval.test_racetrack_goals=0", "eval.hard_goals=0",
                                   "episodes=2"])
    out, finished = train(config, tmp_path / "floor")
    assert finished and (out / "metrics.csv").read_text().count("\n") >= 2


def test_what_reads_the_maps_reads_them_on_the_documented_world_s_own_raster(example):
    """Relabelled goal discs, the crop view's window and the trial log use the world's raster (its
    6 m floor), not the car's 24 m square."""
    import torch

    from amtc.envs.worlds import world_spec
    from amtc.learning.hindsight import HindsightRelabeller
    from amtc.learning.networks import car_window

    spec = world_spec("floor")
    world = example["Floor"](seed=0)
    goal = (1.3, -0.7)
    relabeller = HindsightRelabeller(1, 0.3, 1.0, 0.0, map_raster=spec.raster())
    assert np.array_equal(relabeller._disc(np.array(goal)), world.occupancy(goal, 0.3)[2])
    maps = torch.from_numpy(world.occupancy(goal, 0.3)[None])
    state = torch.tensor([[*world.position, 0.0, 0.0]], dtype=torch.float32)
    window = car_window(maps, state, 5, spec.raster())
    assert window[0, 0, 2, 2] == 1, "the window is centred on the body's own pixel"
