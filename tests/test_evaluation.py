"""Held-out evaluation: seeded reachable cases, per-attempt rates, batching, GIFs."""

import dataclasses
import math

import numpy as np
import pytest
import torch
from PIL import Image
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from amtc.envs import layouts
from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.envs.layouts import Box
from amtc.envs.reachability import free_cells, is_reachable
from amtc.envs.rendering import CAR, GOAL_FILL
from amtc.experiment.builders import make_eval_sets
from amtc.experiment.evaluation import (
    HIT,
    MISS,
    EvalCase,
    EvalEnvPool,
    evaluate_student,
    make_eval_cases,
    save_attempts_gif,
)
from amtc.runs.config import load_config

# The quadrant x > 1, y > 1 sealed off by two walls of boxes: a pocket the car cannot enter.
SEALED = (Box(0.5, 5.5, 1.0, 11.0), Box(5.5, 0.5, 11.0, 1.0))


def in_pocket(point) -> bool:
    return point[0] > 1.0 and point[1] > 1.0


def idle(td: TensorDict) -> TensorDict:
    td.set("action", torch.zeros(td.batch_size[0], 2))
    return td


def steer_to_goal(td: TensorDict) -> TensorDict:
    """A proportional heading controller from the state [x, y, ..., yaw/pi, ..., gx, gy]."""
    state = td.get("state")
    x, y, yaw = state[:, 0], state[:, 1], state[:, 4] * math.pi
    error = torch.atan2(state[:, 8] - y, state[:, 7] - x) - yaw
    error = torch.atan2(torch.sin(error), torch.cos(error))
    steer = torch.clamp(2.0 * error, -0.6, 0.6)
    td.set("action", torch.stack([torch.full_like(steer, 0.7), steer], dim=-1))
    return td


def test_same_seed_gives_the_same_cases_and_another_seed_others():
    first = make_eval_cases("random", 6, seed=11)
    assert first == make_eval_cases("random", 6, seed=11)
    other = make_eval_cases("random", 6, seed=12)
    assert all(a != b for a, b in zip(first, other))


@pytest.mark.parametrize("layout, margin", [("random", 1.0), ("racetrack", 1.0), ("random", 1.5)])
def test_starts_and_goals_are_clear_of_walls_and_boxes_and_apart(layout, margin):
    cases = make_eval_cases(layout, 15, seed=5, margin=margin, success_radius=1.0)
    for case in cases:
        for point in (case.start[:2], case.goal):
            assert layouts.clearance(case.layout, *point) >= margin
            assert all(box.distance(*point) > 0 for box in case.layout)
        assert case.distance >= 2.0
        assert -math.pi <= case.start[2] < math.pi


def test_random_cases_each_draw_a_fresh_layout_of_the_training_distribution():
    cases = make_eval_cases("random", 8, seed=2, n_boxes=4, box_gap=2.0)
    assert len({case.layout for case in cases}) == 8
    for case in cases:
        assert len(case.layout) == 4
        assert all(a.gap_to(b) >= 2.0 for i, a in enumerate(case.layout) for b in case.layout[i + 1 :])


def test_racetrack_cases_lie_in_the_corridor_around_the_island():
    cases = make_eval_cases("racetrack", 20, seed=0)
    island = layouts.racetrack()[0]
    for case in cases:
        assert case.layout == layouts.racetrack()
        for x, y in (case.start[:2], case.goal):
            assert island.distance(x, y) >= 1.0
            assert max(abs(x), abs(y)) > island.size_x / 2


def test_reachability_rejects_a_sealed_pocket_and_narrow_gaps():
    assert not is_reachable(SEALED, (-5.0, -5.0), (6.0, 6.0))
    assert is_reachable(SEALED, (6.0, 6.0), (9.0, 3.0))
    assert is_reachable(SEALED, (-5.0, -5.0), (-5.0, 8.0))
    # Shorten one wall: a 2 m gap lets the car in, a 0.6 m gap (less than the car needs) does not.
    assert is_reachable((Box(0.5, 4.5, 1.0, 9.0), SEALED[1]), (-5.0, -5.0), (6.0, 6.0))
    assert not is_reachable((Box(0.5, 5.2, 1.0, 10.4), SEALED[1]), (-5.0, -5.0), (6.0, 6.0))
    assert not is_reachable(SEALED, (-5.0, -5.0), (5.5, 0.5)), "a goal inside a box is unreachable"


def test_cases_never_join_the_pocket_to_the_outside():
    cases = make_eval_cases(SEALED, 40, seed=1)
    assert all(in_pocket(c.start) == in_pocket(c.goal) for c in cases)
    assert any(in_pocket(c.start) for c in cases) and not all(in_pocket(c.start) for c in cases)


def test_free_cells_agree_with_layout_clearance():
    layout = layouts.racetrack()
    free = free_cells(layout, clearance=0.45, cell=0.5)
    centres = -11.0 + 0.25 + 0.5 * np.arange(44)
    for i, j in np.random.default_rng(0).integers(0, 44, size=(200, 2)):
        assert free[i, j] == (layouts.clearance(layout, centres[i], centres[j]) >= 0.45)


def test_idle_policy_never_succeeds_and_stays_at_the_start():
    cases = make_eval_cases("random", 3, seed=4)
    result = evaluate_student(idle, cases, max_steps=40, num_envs=2)
    assert result.n_attempts == 3 and result.success_rate == 0.0
    assert math.isnan(result.steps_to_goal)
    assert result.attempt_steps.tolist() == [40, 40, 40]
    expected = np.array([case.distance for case in cases])
    np.testing.assert_allclose(result.attempt_distance, expected, atol=1e-3)
    assert result.final_distance == pytest.approx(expected.mean(), abs=1e-3)


def test_steering_controller_reaches_nearby_goals_and_rates_are_per_attempt():
    cases = make_eval_cases("empty", 8, seed=3, max_distance=6.0)
    result = evaluate_student(steer_to_goal, cases, max_steps=150, num_envs=4)
    success = result.attempt_success
    assert result.success_rate >= 0.75
    assert result.success_rate == success.mean()
    assert result.steps_to_goal == result.attempt_steps[success].mean()
    assert np.all(result.attempt_distance[success] <= 1.0)
    assert np.all(result.attempt_steps[success] < 150)
    assert np.all(result.attempt_distance[~success] > 1.0)
    assert result.final_distance == pytest.approx(result.attempt_distance.mean())


def test_results_do_not_depend_on_num_envs():
    cases = make_eval_cases("random", 5, seed=8, max_distance=8.0)
    one = evaluate_student(steer_to_goal, cases, max_steps=100, num_envs=1)
    three = evaluate_student(steer_to_goal, cases, max_steps=100, num_envs=3)
    assert len(set(one.attempt_distance.tolist())) == 5
    np.testing.assert_array_equal(one.attempt_success, three.attempt_success)
    np.testing.assert_array_equal(one.attempt_distance, three.attempt_distance)
    np.testing.assert_array_equal(one.attempt_steps, three.attempt_steps)


@pytest.mark.parametrize("maps", [True, False])
def test_envs_kept_in_a_pool_give_what_fresh_envs_give(maps):
    """Also without maps: a student that reads the state alone does the same in envs that draw none."""
    sets = {layout: make_eval_cases(layout, 4, seed=9, max_distance=6.0) for layout in ("random", "racetrack", "empty")}
    fresh = {name: evaluate_student(steer_to_goal, cases, max_steps=60, num_envs=2) for name, cases in sets.items()}
    pool = EvalEnvPool(2, max_steps=60, success_radius=1.0, maps=maps)
    try:
        for _ in range(2):
            for name, cases in sets.items():
                pooled = evaluate_student(steer_to_goal, cases, max_steps=60, num_envs=2, pool=pool)
                np.testing.assert_array_equal(pooled.attempt_distance, fresh[name].attempt_distance)
                np.testing.assert_array_equal(pooled.attempt_steps, fresh[name].attempt_steps)
        with pytest.raises(ValueError, match="pool holds 2 envs of 60 steps"):
            evaluate_student(steer_to_goal, sets["empty"], max_steps=90, num_envs=2, pool=pool)
    finally:
        pool.close()


def test_one_batched_policy_call_serves_every_running_attempt():
    cases = make_eval_cases("empty", 3, seed=0)
    batches = []

    def recording(td: TensorDict) -> TensorDict:
        assert td.get("state").dtype == torch.float32 and td.get("state").shape[1:] == (9,)
        assert td.get("occupancy").dtype == torch.uint8 and td.get("occupancy").shape[1:] == (3, 75, 75)
        batches.append(td.get("state")[:, 7:9].clone())
        return idle(td)

    evaluate_student(recording, cases, max_steps=10, num_envs=2)
    assert [len(b) for b in batches] == [2] * 10 + [1] * 10
    goals = torch.tensor([case.goal for case in cases], dtype=torch.float32)
    assert torch.equal(batches[0], goals[:2]) and torch.equal(batches[-1], goals[2:])


class _Brake(torch.nn.Module):
    """Full lock, no throttle, and a term that reads the map: still an idle car."""

    def forward(self, state: torch.Tensor, occupancy: torch.Tensor) -> torch.Tensor:
        steer = torch.full_like(state[:, :1], 0.6) + 0 * occupancy.float().mean((1, 2, 3))[:, None]
        return torch.cat([torch.zeros_like(steer), steer], dim=-1)


def test_a_tensordict_module_actor_is_accepted():
    actor = TensorDictModule(_Brake(), in_keys=["state", "occupancy"], out_keys=["action"])
    cases = make_eval_cases("empty", 2, seed=6)
    result = evaluate_student(actor, cases, max_steps=20)
    assert result.success_rate == 0.0 and result.attempt_steps.tolist() == [20, 20]


def test_bad_policy_output_and_bad_cases_raise_clear_errors():
    cases = make_eval_cases("empty", 2, seed=0)
    with pytest.raises(ValueError, match="action"):
        evaluate_student(lambda td: td, cases, max_steps=5)
    with pytest.raises(ValueError, match="shape"):
        evaluate_student(lambda td: td.set("action", torch.zeros(len(td), 3)), cases, max_steps=5)
    near = EvalCase((), (0.0, 0.0, 0.0), (0.5, 0.0))
    with pytest.raises(ValueError, match="within success_radius"):
        evaluate_student(idle, [near], max_steps=5)
    with pytest.raises(ValueError, match="min_distance"):
        make_eval_cases("empty", 2, seed=0, min_distance=1.0, success_radius=1.0)
    with pytest.raises(ValueError, match="layout"):
        make_eval_cases("maze", 2, seed=0)


def test_a_runs_held_out_sets_follow_its_config_and_are_the_same_every_time():
    config = load_config("default")
    sets = make_eval_sets(config)
    assert len(sets["train"]) == config.eval.train_goals and len(sets["racetrack"]) == config.eval.racetrack_goals
    assert all(case.layout == layouts.racetrack() for case in sets["racetrack"])
    assert all(2.0 <= case.distance <= config.eval.max_goal_distance for case in sets["train"])
    again = make_eval_sets(config)
    assert [(c.start, c.goal) for c in sets["train"]] == [(c.start, c.goal) for c in again["train"]]


def test_the_test_sets_are_drawn_like_the_held_out_ones_from_their_own_seed():
    config = load_config("default")
    sets = make_eval_sets(config, test=True)
    assert list(sets) == ["train", "racetrack", "test", "test_racetrack"]
    assert sets["train"] == make_eval_sets(config)["train"] and "test" not in make_eval_sets(config)
    assert len(sets["test"]) == config.eval.test_goals
    assert len(sets["test_racetrack"]) == config.eval.test_racetrack_goals
    assert all(case.layout == layouts.racetrack() for case in sets["test_racetrack"])
    assert all(case.layout == () for case in sets["test"])
    assert all(2.0 <= case.distance <= config.eval.max_goal_distance for case in sets["test"])
    held_out = {(case.start, case.goal) for name in ("train", "racetrack") for case in sets[name]}
    assert not held_out & {(case.start, case.goal) for name in ("test", "test_racetrack") for case in sets[name]}
    off = dataclasses.replace(config, eval=dataclasses.replace(config.eval, test_goals=0, test_racetrack_goals=0))
    assert list(make_eval_sets(off, test=True)) == ["train", "racetrack"]


def test_gif_of_attempts_is_written_with_many_frames(tmp_path):
    cases = make_eval_cases("empty", 2, seed=3, max_distance=6.0)
    path = save_attempts_gif(steer_to_goal, cases, tmp_path / "attempts.gif", max_steps=30, every=5)
    with Image.open(path) as image:
        assert image.format == "GIF" and image.size == (480, 480)
        assert image.n_frames == 14, "a frame every 5 steps and at the start, two attempts"


def frames_of(path) -> list[np.ndarray]:
    with Image.open(path) as image:
        frames = []
        for index in range(image.n_frames):
            image.seek(index)
            frames.append(np.asarray(image.convert("RGB")))
    return frames


def plain_render(case, success_radius=1.0) -> np.ndarray:
    env = GoalReachingEnv(layout="empty", success_radius=success_radius, spawn_margin=0.5,
                          render_mode="rgb_array")
    env.reset(options={"layout": case.layout, "pose": case.start, "goal": case.goal})
    picture = env.render()
    env.close()
    return picture


def has_colour(picture: np.ndarray, colour) -> bool:
    return bool(np.all(picture == colour, axis=-1).any())


def test_gif_frames_are_the_envs_render_captioned_with_set_attempt_step_and_outcome(tmp_path):
    cases = make_eval_cases("empty", 2, seed=3, max_distance=6.0)
    outcome = evaluate_student(steer_to_goal, cases, max_steps=90)
    assert outcome.attempt_success.tolist() == [True, False], "one hit and one miss to show"
    path = save_attempts_gif(steer_to_goal, {"held-out": cases}, tmp_path / "a.gif", max_steps=90, every=5)
    frames = frames_of(path)
    per_attempt = [steps // 5 + 1 + (steps % 5 != 0) for steps in outcome.attempt_steps.tolist()]
    assert len(frames) == sum(per_attempt)
    first, last = [0, per_attempt[0]], [per_attempt[0] - 1, len(frames) - 1]
    band = slice(0, 20)  # the top wall band, where the caption goes
    for index, case in zip(first, cases):
        plain = plain_render(case)
        assert np.array_equal(frames[index][band.stop:], plain[band.stop:]), "the arena is the env's render"
        assert not np.array_equal(frames[index][band], plain[band]), "the caption is written on the frame"
    assert not np.array_equal(frames[first[0]][band], frames[first[1]][band]), "attempts are numbered"
    assert not np.array_equal(frames[1][band], frames[2][band]), "the step counts up"
    assert has_colour(frames[last[0]][band], HIT) and not has_colour(frames[last[0]][band], MISS)
    assert has_colour(frames[last[1]][band], MISS) and not has_colour(frames[last[1]][band], HIT)
    assert not has_colour(frames[first[0]][band], HIT) and not has_colour(frames[first[0]][band], MISS)


def test_frames_draw_the_car_larger_than_life_and_the_goal_disc_at_the_success_radius():
    case = make_eval_cases("empty", 1, seed=3)[0]
    pixels_per_metre = 480 / 24
    car_area = 0.46 * 0.30 * pixels_per_metre**2
    narrow, wide = plain_render(case, success_radius=1.0), plain_render(case, success_radius=2.0)
    assert np.all(narrow == CAR, axis=-1).sum() >= 4 * car_area, "at least twice as long and wide"
    disc = [np.all(picture == GOAL_FILL, axis=-1).sum() for picture in (narrow, wide)]
    assert 0.5 * math.pi * pixels_per_metre**2 <= disc[0] <= math.pi * pixels_per_metre**2
    assert disc[1] > 3.5 * disc[0], "the disc grows with the success radius"


@pytest.mark.parametrize("name, message", [
    ("attempts.txt", "end in .gif"), ("missing/attempts.gif", "does not exist"), ("folder.gif", "is a folder"),
])
def test_a_gif_path_that_cannot_be_written_is_refused_before_any_attempt_runs(tmp_path, name, message):
    calls = []

    def counting(td: TensorDict) -> TensorDict:
        calls.append(len(td))
        return idle(td)

    (tmp_path / "folder.gif").mkdir()
    cases = make_eval_cases("empty", 1, seed=0)
    with pytest.raises(ValueError, match=message):
        save_attempts_gif(counting, cases, tmp_path / name, max_steps=5)
    assert calls == []


def test_cases_drawn_with_the_smallest_margin_can_start_close_to_a_wall():
    cases = make_eval_cases("racetrack", 10, seed=0, margin=0.5)
    assert any(layouts.clearance(case.layout, *case.start[:2]) < 1.0 for case in cases)
    result = evaluate_student(idle, cases, max_steps=2)
    np.testing.assert_allclose(result.attempt_distance, [case.distance for case in cases], atol=1e-2)


def test_noting_collisions_changes_no_result_and_flags_the_attempts_that_hit_a_box():
    """Driving straight at a goal behind a box hits the box; a goal in the open does not."""
    box = (Box(3.0, 0.0, 2.0, 2.0),)
    cases = (EvalCase(box, (0.0, 0.0, 0.0), (6.0, 0.0)), EvalCase(box, (0.0, -6.0, 0.0), (4.0, -6.0)))
    plain = evaluate_student(steer_to_goal, cases, max_steps=80, num_envs=2)
    noted = evaluate_student(steer_to_goal, cases, max_steps=80, num_envs=2, contacts=True)
    assert plain.attempt_collided is None
    for field in ("attempt_success", "attempt_distance", "attempt_steps"):
        assert np.array_equal(getattr(plain, field), getattr(noted, field))
    assert noted.attempt_collided.tolist() == [True, False]
    assert noted.attempt_success.tolist() == [False, True]


def test_crosses_says_whether_the_straight_way_to_the_goal_passes_through_a_box():
    box = (Box(3.0, 0.0, 2.0, 2.0),)
    assert layouts.crosses(box, (0.0, 0.0, 1.0), (6.0, 0.0))
    assert layouts.crosses(box, (0.0, 0.9), (6.0, 0.9))
    assert layouts.crosses(box, (3.0, -5.0), (3.0, 5.0))  # a vertical segment
    assert not layouts.crosses(box, (0.0, 2.5), (6.0, 2.5))
    assert not layouts.crosses(box, (0.0, 0.0), (1.5, 0.0))  # stops short of the box
    assert not layouts.crosses(box, (0.0, 3.0), (3.0, 6.0))
    assert not layouts.crosses((), (0.0, 0.0), (6.0, 0.0))
