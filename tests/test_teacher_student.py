import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo.test import api_test, render_test, seed_test

from amtc import teacher_student_v0
from amtc.envs import observations
from amtc.envs.rendering import STUDENT_PATH, TEACHER_PATH
from amtc.envs.rules import STUDENT_PHASE, TEACHER_PHASE

SMALL = dict(teacher_steps=8, student_steps=12)
IDLE = np.zeros(2, dtype=np.float32)
DRIVE = np.array([1.0, 0.3], dtype=np.float32)
INFO_TYPES = {
    "trial": int,
    "phase": int,
    "teacher": int,
    "goal": np.ndarray,
    "phase_step": int,
    "trial_done": bool,
    "success": bool,
    "distance": float,
}


@pytest.fixture
def make():
    """Build raw games and close them after the test."""
    games = []

    def build(**kwargs):
        game = teacher_student_v0.raw_env(**{**SMALL, **kwargs})
        games.append(game)
        return game

    yield build
    for game in games:
        game.close()


def play(game, policy, seed=None, limit=10_000):
    """Play a whole episode; returns (agent, info after its turn, rewards of that turn) per turn."""
    game.reset(seed=seed)
    turns = []
    for _ in range(limit):
        if not game.agents:
            return turns
        agent = game.agent_selection
        done = game.terminations[agent] or game.truncations[agent]
        game.step(None if done else policy(agent, game))
        turns.append((agent, dict(game.infos.get(agent, {})), dict(game.rewards)))
    raise AssertionError("the episode did not end")


def idle(agent, game):
    return IDLE


def drive_teachers(agent, game):
    return IDLE if agent == "student_0" else DRIVE


# PettingZoo and TorchRL interoperability ----------------------------------------------------


def test_pettingzoo_api_test():
    game = teacher_student_v0.env(n_teachers=2, goals_per_teacher=2, teacher_steps=5, student_steps=8)
    api_test(game, num_cycles=300)
    game.close()


def test_pettingzoo_seed_test():
    seed_test(lambda: teacher_student_v0.env(n_teachers=2, goals_per_teacher=1, **SMALL), num_cycles=100)


def test_pettingzoo_render_test():
    import matplotlib

    matplotlib.use("Agg")  # "human" frames go to a figure that no screen shows
    render_test(lambda render_mode=None: teacher_student_v0.env(render_mode=render_mode, **SMALL))


def test_metadata():
    assert teacher_student_v0.raw_env.metadata == {
        "name": "teacher_student_v0",
        "render_modes": ["rgb_array", "human"],
        "render_fps": 30,
        "is_parallelizable": False,
    }


def test_torchrl_wrapper_specs_and_collector_episode():
    from torchrl.collectors import Collector
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import RandomPolicy, check_env_specs

    def wrap(game):
        return PettingZooWrapper(
            env=game,
            use_mask=True,
            group_map={"teacher": ["teacher_0", "teacher_1"], "student": ["student_0"]},
        )

    game = teacher_student_v0.env(n_teachers=2, goals_per_teacher=1, teacher_steps=4, student_steps=6)
    env = wrap(game)
    check_env_specs(env, seed=0)
    max_turns = 2 * (4 + 6)
    collector = Collector(
        env, RandomPolicy(env.full_action_spec), frames_per_batch=max_turns, total_frames=max_turns
    )
    batch = next(iter(collector))
    collector.shutdown()
    ends = batch["next", "done"].squeeze(-1).nonzero().flatten()
    assert len(ends) >= 1, "a random episode must end within its most turns"
    episode = batch[: int(ends[0]) + 1]
    trial_done = episode["next", "student", "info", "trial_done"].squeeze(-1).squeeze(-1).bool()
    assert int(trial_done.sum()) == 2
    student_rewards = episode["next", "student", "reward"].squeeze(-1).squeeze(-1)
    assert set(student_rewards[trial_done].tolist()) <= {0.0, 5.0}
    assert not student_rewards[~trial_done].any()
    teacher_rewards = episode["next", "teacher", "reward"].squeeze(-1)
    assert set(teacher_rewards.sum(-1)[trial_done].tolist()) <= {-5.0, 5.0}
    assert bool(episode["next", "teacher", "terminated"][-1].all())
    assert bool(episode["next", "student", "terminated"][-1].all())
    env.close()


# Construction --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, value",
    [
        ("n_teachers", 0),
        ("n_teachers", 1.5),
        ("goals_per_teacher", 0),
        ("teacher_steps", -1),
        ("student_steps", True),
        ("success_radius", 0.0),
        ("success_radius", float("nan")),
        ("student_success_reward", float("inf")),
        ("teacher_failure_reward", "five"),
        ("goal_offset", (0.8, 0.6)),
        ("goal_offset", 0.7),
        ("goal_offset", (100.0, 100.0)),
        ("success_radius", "1.0"),
        ("layout", "maze"),
        ("layout", [(30.0, 0.0)]),
        ("render_mode", "ansi"),
        ("maps", "no"),
    ],
)
def test_invalid_argument_raises_value_error_naming_it(name, value):
    with pytest.raises(ValueError, match=name):
        teacher_student_v0.raw_env(**{name: value})


def test_agents_and_memoised_spaces(make):
    game = make(n_teachers=3)
    assert game.possible_agents == ["teacher_0", "teacher_1", "teacher_2", "student_0"]
    for agent in game.possible_agents:
        assert game.observation_space(agent) is game.observation_space(agent)
        assert game.action_space(agent) is game.action_space(agent)
        assert game.action_space(agent) == observations.action_space()
    assert game.observation_space("teacher_1") == observations.teacher_space()
    assert game.observation_space("student_0") == observations.student_space()
    assert game.observation_space("teacher_0") is not game.observation_space("teacher_1")


# Semantics with scripted players -------------------------------------------------------------


def test_idle_teacher_and_idle_student_give_a_student_success(make):
    game = make()
    turns = play(game, idle, seed=0)
    student_turns = [(info, rewards) for agent, info, rewards in turns if agent == "student_0"]
    info, rewards = student_turns[0]
    assert info["trial_done"] and info["success"] and info["phase_step"] == 1
    assert info["distance"] <= game.success_radius
    assert rewards["student_0"] == 5.0 and rewards["teacher_0"] == -5.0
    assert sum(1 for info, _ in student_turns if info.get("trial_done")) == 4


def test_rewards_are_per_step_and_accumulate_until_the_agents_turn(make):
    game = make(goals_per_teacher=2)
    game.reset(seed=0)
    for _ in range(game.teacher_steps + 1):
        game.step(IDLE)
    assert game.rewards == {"teacher_0": -5.0, "student_0": 5.0}
    assert game.agent_selection == "teacher_0" and game.infos["teacher_0"]["trial_done"]
    assert game.last()[1] == -5.0
    game.step(IDLE)
    assert game.rewards == {"teacher_0": 0.0, "student_0": 0.0}
    assert game.last()[1] == 0.0
    for _ in range(game.teacher_steps - 1):
        game.step(IDLE)
    assert game.agent_selection == "student_0"
    assert game.last()[1] == 5.0


def test_student_starts_from_the_teachers_exact_start(make):
    game = make(layout="random")
    game.reset(seed=3)
    teacher_first = game.observe("teacher_0")
    for _ in range(game.teacher_steps):
        game.step(DRIVE)
    assert game.agent_selection == "student_0"
    student_first = game.observe("student_0")
    assert np.array_equal(student_first["state"][:7], teacher_first["state"])
    assert np.array_equal(student_first["occupancy"][:2], teacher_first["occupancy"])
    assert game.world.position == game.start_position


def test_goal_is_where_the_teacher_stopped(make):
    game = make(layout="empty", teacher_steps=30)
    game.reset(seed=1)
    for _ in range(game.teacher_steps - 1):
        game.step(DRIVE)
    game.step(DRIVE)
    stopped = game.teacher_path[-1]
    assert game.goal == stopped
    assert math.dist(stopped, game.start_position) > 1.5
    assert np.array_equal(game.infos["student_0"]["goal"], np.float32(stopped))
    assert np.array_equal(game.observe("student_0")["state"][7:], np.float32(stopped))
    assert np.array_equal(game.observe("teacher_0")["state"][:2], np.float32(stopped))


def test_goal_offset_is_added_on_each_axis(make):
    game = make(goal_offset=(0.6, 0.8))
    game.reset(seed=2)
    for _ in range(game.teacher_steps):
        game.step(IDLE)
    stopped = game.teacher_path[-1]
    offset = np.subtract(game.goal, stopped)
    assert np.all((offset >= 0.6) & (offset <= 0.8))


def test_failing_student_takes_exactly_student_steps(make):
    game = make(goal_offset=(5.0, 5.0))
    turns = play(game, idle, seed=1)  # a start 5 m clear of the walls: the offset is not clamped
    first_trial = [(agent, info, rewards) for agent, info, rewards in turns if info.get("trial") == 0]
    student = [(info, rewards) for agent, info, rewards in first_trial if agent == "student_0"]
    assert len(student) == game.student_steps
    assert [info["trial_done"] for info, _ in student] == [False] * (game.student_steps - 1) + [True]
    info, rewards = student[-1]
    assert not info["success"]
    assert info["distance"] == pytest.approx(5 * math.sqrt(2), abs=0.05)
    assert rewards["student_0"] == 0.0 and rewards["teacher_0"] == 5.0


def test_teacher_order_trial_count_and_simultaneous_end(make):
    game = make(n_teachers=2, goals_per_teacher=2)
    turns = play(game, drive_teachers, seed=4)
    live = [(agent, info) for agent, info, _ in turns if info]
    teachers_of_trials = []
    for agent, info in live:
        if agent != "student_0" and info["phase_step"] == 1:
            teachers_of_trials.append(agent)
    assert teachers_of_trials == ["teacher_0", "teacher_0", "teacher_1", "teacher_1"]
    assert [info["trial"] for agent, info in live if info["trial_done"]] == [0, 1, 2, 3]
    for trial in range(4):
        assert sum(1 for agent, info in live if agent != "student_0" and info["trial"] == trial) == 8
    dead = turns[len(live):]
    assert sorted(agent for agent, _, _ in dead) == sorted(game.possible_agents)
    assert len(set(agent for agent, _, _ in dead)) == len(dead)
    assert game.agents == []


def test_all_agents_terminate_together_after_the_last_trial(make):
    game = make(n_teachers=2, goals_per_teacher=1)
    game.reset(seed=0)
    while not all(game.terminations.values()):
        assert not any(game.terminations.values()) and not any(game.truncations.values())
        game.step(IDLE)
    assert game.infos["student_0"]["trial"] == 1 and game.infos["student_0"]["trial_done"]
    assert not any(game.truncations.values())
    with pytest.raises(ValueError, match="None"):
        game.step(IDLE)
    while game.agents:
        game.step(None)
    with pytest.raises(RuntimeError, match="reset"):
        game.step(None)


def test_infos_keep_keys_and_types_from_reset_on(make):
    game = make(n_teachers=2, goals_per_teacher=1, goal_offset=(5.0, 5.0))
    game.reset(seed=0)
    seen = [game.infos]
    while not all(game.terminations.values()):
        game.step(drive_teachers(game.agent_selection, game))
        seen.append(game.infos)
    for infos in seen:
        assert set(infos) == set(game.possible_agents)
        for info in infos.values():
            assert {key: type(value) for key, value in info.items()} == INFO_TYPES
            assert info["goal"].dtype == np.float32 and info["goal"].shape == (2,)
    reset_info = seen[0]["student_0"]
    assert reset_info["trial"] == 0 and reset_info["phase"] == TEACHER_PHASE
    assert reset_info["phase_step"] == 0 and not reset_info["trial_done"]
    student_infos = [infos["student_0"] for infos in seen if infos["student_0"]["phase"] == STUDENT_PHASE]
    assert {info["teacher"] for info in student_infos} == {0, 1}
    assert all(info["distance"] == 0.0 and not info["success"] for info in student_infos if not info["trial_done"])


def test_reset_infos_put_the_goal_at_the_start_until_it_is_set(make):
    game = make()
    game.reset(seed=5)
    start = np.float32(game.start_position)
    assert game.goal is None
    assert np.array_equal(game.infos["teacher_0"]["goal"], start)
    assert np.array_equal(game.observe("student_0")["state"][7:], start)
    assert game.observation_space("student_0").contains(game.observe("student_0"))


def test_observe_is_valid_for_every_agent_at_every_turn(make):
    game = make(n_teachers=2, goals_per_teacher=1)
    rng = np.random.default_rng(0)
    game.reset(seed=0)
    while game.agents:
        for agent in game.possible_agents:
            assert game.observation_space(agent).contains(game.observe(agent)), agent
        done = game.terminations[game.agent_selection]
        game.step(None if done else rng.uniform([0, -0.6], [1, 0.6]))
    with pytest.raises(ValueError, match="unknown agent"):
        game.observe("teacher_9")


def test_student_observation_matches_the_shared_builder(make):
    game = make(layout="random", student_steps=20)
    rng = np.random.default_rng(1)
    game.reset(seed=1)
    checked = 0
    while not all(game.terminations.values()):
        if game.agent_selection == "student_0":
            expected = observations.student_observation(game.world, game.goal, game.success_radius)
            assert data_equivalence(game.observe("student_0"), expected, exact=True)
            checked += 1
        game.step(rng.uniform([0, -0.6], [1, 0.6]))
    assert checked >= 4


def test_waiting_agents_see_the_outcome_of_their_own_last_action(make):
    game = make(goal_offset=(5.0, 5.0))
    game.reset(seed=0)
    for _ in range(game.teacher_steps):
        game.step(DRIVE)
    teacher_final = game.observe("teacher_0")
    assert np.array_equal(teacher_final["state"][:2], np.float32(game.teacher_path[-1]))
    for _ in range(game.student_steps):
        game.step(DRIVE)
    assert game.infos["student_0"]["trial_done"] and game.agent_selection == "teacher_0"
    student_final = game.observe("student_0")
    assert not np.array_equal(student_final["state"][:2], np.float32(game.start_position))
    assert np.array_equal(game.observe("teacher_0")["state"][:2], np.float32(game.start_position))


def test_inspection_properties_follow_the_game(make):
    game = make(goals_per_teacher=2, goal_offset=(5.0, 5.0))
    game.reset(seed=0)
    info = game.infos["teacher_0"]
    assert (info["trial"], info["phase"], info["teacher"], game.goal) == (0, TEACHER_PHASE, 0, None)
    assert game.teacher_path == (game.start_position,) and game.student_path == ()
    for _ in range(game.teacher_steps):
        game.step(DRIVE)
    assert game.infos["student_0"]["phase"] == TEACHER_PHASE and game.agent_selection == "student_0"
    assert len(game.teacher_path) == game.teacher_steps + 1
    assert game.student_path == (game.start_position,)
    game.step(DRIVE)
    assert len(game.student_path) == 2 and game.student_path[0] == game.teacher_path[0]
    for _ in range(game.student_steps - 1):
        game.step(DRIVE)
    info = game.infos["student_0"]
    assert (info["trial"], info["phase"], info["trial_done"], game.goal) == (0, STUDENT_PHASE, True, None)
    assert game.agent_selection == "teacher_0"
    assert game.student_path == () and game.teacher_path == (game.start_position,)


@pytest.mark.parametrize(
    "action", [[np.nan, 0.0], [0.5, np.inf], [0.5], [[0.5, 0.0]], "fast", None]
)
def test_bad_action_raises_and_leaves_the_game_unchanged(make, action):
    game = make(goal_offset=(5.0, 5.0))
    game.reset(seed=0)
    for _ in range(game.teacher_steps + 2):
        game.step(DRIVE)
    before = (game.observe(game.agent_selection), game.agent_selection, game.world.steps)
    infos = game.infos
    with pytest.raises(ValueError):
        game.step(action)
    after = (game.observe(game.agent_selection), game.agent_selection, game.world.steps)
    assert data_equivalence(before, after, exact=True)
    assert game.infos is infos and game.infos["student_0"]["phase_step"] == 2
    assert game.agent_selection == "student_0" and game.infos["student_0"]["phase"] == STUDENT_PHASE


def test_out_of_box_actions_are_clipped(make):
    clipped, wild = make(), make()
    clipped.reset(seed=0)
    wild.reset(seed=0)
    for _ in range(5):
        clipped.step([1.0, 0.6])
        wild.step([3.0, 2.0])
    assert data_equivalence(clipped.observe("teacher_0"), wild.observe("teacher_0"), exact=True)


def test_same_seed_same_episode_other_seed_differs(make):
    def record(game, seed):
        rng = np.random.default_rng(11)
        game.reset(seed=seed)
        history = []
        while not all(game.terminations.values()):
            history.append(game.observe(game.agent_selection))
            game.step(rng.uniform([0, -0.6], [1, 0.6]))
        return history, [game.rewards, game.infos]

    first, second, other = make(goal_offset=(0.0, 1.0)), make(goal_offset=(0.0, 1.0)), make()
    assert data_equivalence(record(first, 7), record(second, 7), exact=True)
    assert data_equivalence(record(first, 7), record(first, 7), exact=True)
    assert not data_equivalence(record(first, 7)[0][0], record(other, 8)[0][0])


def test_without_maps_the_game_is_the_same_but_for_zero_occupancy(make):
    def record(game):
        rng = np.random.default_rng(3)
        game.reset(seed=5)
        history = []
        while not all(game.terminations.values()):
            history.append(game.observe(game.agent_selection))
            game.step(rng.uniform([0, -0.6], [1, 0.6]))
        return history, [game.rewards, game.infos]

    drawn, blank = record(make(layout="random")), record(make(layout="random", maps=False))
    assert data_equivalence([[o["state"] for o in drawn[0]], drawn[1]],
                            [[o["state"] for o in blank[0]], blank[1]], exact=True)
    assert all(o["occupancy"].any() for o in drawn[0])
    assert not any(o["occupancy"].any() for o in blank[0])
    game = make(maps=False)
    game.reset(seed=0)
    for agent in game.agents:
        assert game.observation_space(agent).contains(game.observe(agent))


# Rendering and lifetime ----------------------------------------------------------------------


def test_render_draws_both_paths(make):
    game = make(render_mode="rgb_array", teacher_steps=40, student_steps=40, layout="empty")
    game.reset(seed=0)
    for _ in range(game.teacher_steps):
        game.step(DRIVE)
    for _ in range(20):
        game.step(np.array([1.0, -0.6], dtype=np.float32))
    assert game.agent_selection == "student_0"
    frame = game.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    for colour in (TEACHER_PATH, STUDENT_PATH):
        assert np.all(frame == colour, axis=-1).any(), colour


def test_render_without_render_mode_returns_none(make):
    game = make()
    game.reset(seed=0)
    assert game.render() is None


def test_close_twice_is_safe_and_stops_the_game(make):
    game = make()
    game.reset(seed=0)
    game.close()
    game.close()
    with pytest.raises(RuntimeError):
        game.step(IDLE)


def test_an_offset_goal_never_leaves_the_arena(make):
    game = make(goal_offset=(11.0, 11.0))
    for seed in range(3):
        game.reset(seed=seed)
        for _ in range(game.teacher_steps):
            game.step(IDLE)
        assert max(abs(v) for v in game.goal) <= 10.5


def test_last_after_the_end_and_a_negative_seed_are_clear_errors():
    game = teacher_student_v0.env(n_teachers=1, goals_per_teacher=1, **SMALL)
    with pytest.raises(ValueError, match="seed must be None or a non-negative integer, got -1"):
        game.reset(seed=-1)
    game.reset(seed=0)
    for _ in game.agent_iter():
        _, _, terminated, truncated, _ = game.last()
        game.step(None if terminated or truncated else IDLE)
    with pytest.raises(RuntimeError, match="reset"):
        game.last()
    with pytest.raises(RuntimeError, match="reset"):
        game.unwrapped.last()
    game.close()


@pytest.mark.parametrize("noise", [0.1, 0.5])
def test_start_noise_moves_the_students_start_within_its_distance_and_turn_from_the_game_seed(noise):
    """An imperfect reset: the student starts within ``noise`` m of the teacher's start, turned by at
    most ``noise`` rad, at rest; the same seed moves it the same way."""

    def student_starts(seed):
        game = teacher_student_v0.raw_env(teacher_steps=8, student_steps=2, layout="empty", start_noise=noise)
        game.reset(seed=seed)
        moved, teacher = [], game.observe("teacher_0")["state"].copy()
        while game.agents:
            agent = game.agent_selection
            if game.terminations[agent]:
                game.step(None)
                continue
            game.step(np.array([1.0, 0.3], np.float32))
            if agent == "teacher_0" and game.agent_selection == "student_0":
                moved.append((teacher, game.observe("student_0")["state"][:7].copy()))
            elif agent == "student_0" and game.agent_selection == "teacher_0":
                teacher = game.observe("teacher_0")["state"].copy()
        game.close()
        return moved

    first, again = student_starts(3), student_starts(3)
    assert len(first) == 4
    for (teacher, student), (_, repeat) in zip(first, again):
        assert np.array_equal(student, repeat)
        assert 0 < np.hypot(*(student[:2] - teacher[:2])) <= noise + 1e-5
        turn = (student[4] - teacher[4]) * np.pi
        assert abs((turn + np.pi) % (2 * np.pi) - np.pi) <= noise + 1e-5
        assert np.all(student[5:7] == 0)


def test_a_negative_start_noise_is_refused():
    with pytest.raises(ValueError, match="start_noise must be >= 0"):
        teacher_student_v0.raw_env(start_noise=-0.1)
