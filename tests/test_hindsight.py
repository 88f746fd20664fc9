"""Hindsight relabelling, map-free replay and the car-centred map window."""

import dataclasses
import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from amtc.envs import raster
from amtc.envs.world import CarWorld
from amtc.experiment.builders import make_buffers, make_network, make_relabeller
from amtc.experiment.train import store
from amtc.learning.hindsight import HindsightRelabeller
from amtc.learning.networks import LIGHT, car_window, make_actor
from amtc.learning.replay import without_maps
from amtc.learning.trials import Trial, TrialRecord
from amtc.runs.config import load_config

RADIUS = 1.0
GOAL = (6.0, -4.0)


def real_attempt(steps=40, seed=3):
    """A student attempt in the transition format, driven through a real world."""
    world = CarWorld(layout="racetrack", seed=seed)
    world.reset(seed=seed)
    rng = np.random.default_rng(seed)

    def view():
        state = np.concatenate([world.state(), np.float32(GOAL)])
        return torch.from_numpy(state), torch.from_numpy(world.occupancy(goal=GOAL, goal_radius=RADIUS))

    rows = []
    for _ in range(steps):
        state, occupancy = view()
        action = np.array([rng.uniform(0.5, 1.0), rng.uniform(-0.6, 0.6)], dtype=np.float32)
        world.step(action)
        next_state, next_occupancy = view()
        rows.append((state, occupancy, torch.from_numpy(action), next_state, next_occupancy))
    world.close()
    state, occupancy, action, next_state, next_occupancy = (torch.stack(column) for column in zip(*rows))
    flags = torch.zeros(steps, 1, dtype=torch.bool)
    flags_last = flags.clone()
    flags_last[-1] = True
    return TensorDict({
        "state": state, "occupancy": occupancy, "action": action,
        "teacher_index": torch.zeros(steps, dtype=torch.int64),
        "next": {"state": next_state, "occupancy": next_occupancy, "reward": torch.zeros(steps, 1),
                 "terminated": flags, "truncated": flags_last, "done": flags_last.clone()},
    }, batch_size=[steps])


def test_relabelled_transitions_show_their_new_goal_as_the_world_draws_it_and_get_the_games_reward():
    attempt = real_attempt()
    torch.manual_seed(0)
    copies = HindsightRelabeller(3, RADIUS, 5.0, 0.0).relabel(attempt)
    assert copies.shape[0] == 3 * attempt.shape[0]
    world = CarWorld(layout="racetrack")
    world.reset(seed=3)
    achieved = attempt["next", "state"][:, :2]
    for i in range(copies.shape[0]):
        step = i // 3
        goal = copies["state"][i, 7:9]
        later = [j for j in range(step, attempt.shape[0]) if torch.equal(achieved[j], goal)]
        assert later, f"copy {i}: its goal is no position the car reached at or after step {step}"
        assert torch.equal(copies["next", "state"][i, 7:9], goal)
        drawn = world.occupancy(goal=tuple(goal.tolist()), goal_radius=RADIUS)[2]
        assert np.array_equal(copies["occupancy"][i, 2].numpy(), drawn)
        assert np.array_equal(copies["next", "occupancy"][i, 2].numpy(), drawn)
        assert torch.equal(copies["occupancy"][i, :2], attempt["occupancy"][step, :2])
        assert torch.equal(copies["action"][i], attempt["action"][step])
        hit = math.dist(achieved[step].tolist(), goal.tolist()) <= RADIUS
        assert copies["next", "reward"][i].item() == (5.0 if hit else 0.0)
        assert copies["next", "terminated"][i].item() == hit == copies["next", "done"][i].item()
        assert not copies["next", "truncated"][i].item()
    world.close()


def test_future_goals_cover_every_later_step_and_follow_the_torch_seed():
    relabeller = HindsightRelabeller(4, RADIUS, 5.0, 0.0)
    torch.manual_seed(1)
    chosen = relabeller.goals(10)
    assert (chosen >= torch.arange(10)[:, None]).all() and (chosen <= 9).all()
    assert (chosen[-1] == 9).all()
    torch.manual_seed(1)
    assert torch.equal(relabeller.goals(10), chosen)
    torch.manual_seed(2)
    many = torch.cat([relabeller.goals(10)[0] for _ in range(200)])
    assert set(many.tolist()) == set(range(10))


def test_bad_relabelling_count_is_refused():
    with pytest.raises(ValueError, match="k must be an int >= 0"):
        HindsightRelabeller(-1, RADIUS, 5.0, 0.0)
    assert make_relabeller(load_config("smoke")) is None
    assert make_relabeller(load_config("smoke", ["her.traces=true"])).k == 0
    with pytest.raises(ValueError, match="her.traces"):
        load_config("no-curriculum", ["her.traces=true"])


def test_stored_trials_get_their_hindsight_copies_and_lose_their_maps_when_no_network_reads_them():
    config = load_config("smoke", ["her.goals=2", "network.map_view=none", "td3.buffer_size=1000"])
    attempt = real_attempt(steps=12)
    trial = Trial(None, attempt, None, TrialRecord(0, False, 0.0, 5.0, 3.0, 12, 0))
    buffers = make_buffers(config)
    torch.manual_seed(0)
    store(trial, buffers, make_relabeller(config), maps=make_network(config).map_view != "none")
    student = buffers["student"]
    assert len(student) == 12 * 3
    stored = student.storage.get(torch.arange(len(student)))
    assert stored["occupancy"].shape[1:] == (3, 1, 1) and not stored["occupancy"].any()
    assert torch.equal(stored["state"][:12], attempt["state"])


def teacher_drive_and_attempt(steps=30):
    """A teacher's drive (teacher transitions) and a student attempt whose goal is where it ended."""
    drive = real_attempt(steps=steps, seed=5)
    teacher = drive.select("state", "occupancy", "action", "next").clone()
    for key in ("state", ("next", "state")):
        teacher.set(key, drive.get(key)[:, :7].clone())
    for key in ("occupancy", ("next", "occupancy")):
        teacher.set(key, drive.get(key)[:, :2].clone())
    goal = drive["next", "state"][-1, :2]
    world = CarWorld(layout="racetrack")
    world.reset(seed=5)
    disc = torch.from_numpy(world.occupancy(goal=tuple(goal.tolist()), goal_radius=RADIUS)[2])
    world.close()
    attempt = real_attempt(steps=8, seed=6)
    attempt["state"][:, 7:9] = goal
    attempt["occupancy"][:, 2] = disc
    attempt["teacher_index"][:] = 1
    return teacher, attempt, goal, disc


def test_a_teachers_drive_becomes_student_transitions_towards_its_goal_with_the_games_reward():
    teacher, attempt, goal, disc = teacher_drive_and_attempt()
    drive = HindsightRelabeller(0, RADIUS, 5.0, 0.0).drive(teacher, attempt)
    assert drive.shape == teacher.shape and (drive["teacher_index"] == 1).all()
    assert torch.equal(drive["state"][:, :7], teacher["state"]) and (drive["state"][:, 7:9] == goal).all()
    assert torch.equal(drive["next", "state"][:, :7], teacher["next", "state"])
    assert torch.equal(drive["action"], teacher["action"])
    for key in ("occupancy", ("next", "occupancy")):
        assert torch.equal(drive.get(key)[:, :2], teacher.get(key)) and (drive.get(key)[:, 2] == disc).all()
    hits = [math.dist(p, goal.tolist()) <= RADIUS for p in teacher["next", "state"][:, :2].tolist()]
    assert hits[-1] and not hits[0]
    assert drive["next", "reward"].reshape(-1).tolist() == [5.0 if hit else 0.0 for hit in hits]
    assert drive["next", "terminated"].reshape(-1).tolist() == hits == drive["next", "done"].reshape(-1).tolist()


def test_stored_trials_add_the_teachers_drive_and_its_copies_only_with_her_traces():
    teacher, attempt, _, _ = teacher_drive_and_attempt(steps=10)
    trace = attempt.select("state", "occupancy", "action")
    trial = Trial(teacher, attempt, trace, TrialRecord(0, False, 0.0, 5.0, 3.0, 8, 10))
    for traces, expected in ((False, 8 * 3), (True, (8 + 10) * 3)):
        config = load_config("smoke", ["her.goals=2", f"her.traces={str(traces).lower()}", "td3.buffer_size=1000"])
        buffers = make_buffers(config)
        store(trial, buffers, make_relabeller(config), maps=True, drives=config.her.traces)
        assert len(buffers["student"]) == expected
        assert len(buffers["teacher_0"]) == 10 and len(buffers["trace"]) == 8


def test_without_maps_keeps_everything_else_and_a_map_free_network_gives_the_same_actions():
    attempt = real_attempt(steps=6)
    stripped = without_maps(attempt)
    assert stripped["occupancy"].shape == (6, 3, 1, 1) and stripped["next", "occupancy"].shape == (6, 3, 1, 1)
    for key in ("state", "action", ("next", "state"), ("next", "reward")):
        assert torch.equal(stripped[key], attempt[key])
    assert attempt["occupancy"].shape == (6, 3, 75, 75)
    torch.manual_seed(0)
    actor = make_actor(state_dim=9, map_channels=3, network=dataclasses.replace(LIGHT, map_view="none"))
    with torch.no_grad():
        assert torch.equal(actor(attempt.clone())["action"], actor(stripped.clone())["action"])


def test_the_car_window_is_the_map_around_the_cars_pixel_with_walls_beyond_the_edge():
    world = CarWorld(layout="racetrack", seed=0, spawn_margin=0.5)
    side, half = 21, 10
    for seed in range(6):
        world.reset(seed=seed, options={"pose": (-10.4, 10.0 - seed, 0.3)} if seed % 2 else None)
        maps = world.occupancy(goal=GOAL, goal_radius=RADIUS)
        state = torch.from_numpy(np.concatenate([world.state(), np.float32(GOAL)]))[None]
        window = car_window(torch.from_numpy(maps)[None], state, side)[0].numpy()
        padded = np.pad(maps, ((0, 0), (half, half), (half, half)))
        padded[1] = np.pad(maps[1], half, constant_values=1)
        row, column = raster.pixel_of(float(state[0, 0]), float(state[0, 1]))  # the observed position
        assert np.array_equal(window, padded[:, row:row + side, column:column + side]), seed
        assert window[0, half, half] == 1, "the car is at the window's centre"
    world.close()


def test_map_view_and_crop_are_checked_and_a_crop_network_sees_only_the_window():
    with pytest.raises(ValueError, match="map_view"):
        dataclasses.replace(LIGHT, map_view="half")
    with pytest.raises(ValueError, match="crop"):
        dataclasses.replace(LIGHT, map_view="crop", crop=20)
    with pytest.raises(ValueError, match="network.map_view"):
        load_config("smoke", ["network.map_view=half"])
    spec = dataclasses.replace(LIGHT, map_view="crop", crop=11, conv_channels=(4,), kernels=(3,), strides=(2,))
    torch.manual_seed(0)
    actor = make_actor(state_dim=9, map_channels=3, network=spec)
    attempt = real_attempt(steps=2)
    far = attempt.clone()
    far["occupancy"][:, 1, :5, :5] = 1 - far["occupancy"][:, 1, :5, :5]   # a corner far from the car
    near = attempt.clone()
    row, column = raster.pixel_of(float(attempt["state"][0, 0]), float(attempt["state"][0, 1]))
    near["occupancy"][0, 1, row, column + 1] = 1 - near["occupancy"][0, 1, row, column + 1]
    with torch.no_grad():
        base = actor(attempt.clone())["action"]
        assert torch.equal(actor(far)["action"], base)
        assert not torch.equal(actor(near)["action"][0], base[0])


@pytest.mark.slow
def test_a_run_with_relabelling_drives_and_no_maps_resumes_exactly(tmp_path):
    from amtc.experiment.train import train
    from amtc.runs.run_dir import TIME_COLUMNS, metric_columns

    overrides = ["her.goals=2", "her.traces=true", "network.map_view=none", "log.progress_bar=false"]
    columns = [c for c in metric_columns(1) if c not in TIME_COLUMNS]

    def rows(folder):
        import csv
        with open(folder / "metrics.csv", newline="") as file:
            return [{k: row[k] for k in columns} for row in csv.DictReader(file)]

    whole, split = tmp_path / "whole", tmp_path / "split"
    train(load_config("smoke", [*overrides, "episodes=6"]), whole)
    train(load_config("smoke", [*overrides, "episodes=4"]), split)
    train(None, split, resume=True, episodes=6)
    assert rows(split) == rows(whole) and len(rows(whole)) >= 2
