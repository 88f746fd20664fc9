"""The SB3 peers: their configurations, their reward convention under HER, their tuning."""

import json
import math

import numpy as np
import pytest

from amtc.runs.config import load_config
from benchmarks.learning import peer_tuning
from benchmarks.learning.peer_configs import BEST, GRIDS, PEERS, PeerConfig, peer
from benchmarks.learning.peer_tuning import main as tuning_main
from benchmarks.learning.peer_tuning import results, score, winner
from benchmarks.learning.sb3_her import (
    TUNING_SEED,
    evaluation_sets,
    make_model,
    make_training_env,
    reserved_seeds,
    training_case,
)


@pytest.fixture(scope="module")
def config():
    return load_config("default")


def test_every_grid_names_eight_configurations_of_its_own_algorithm_and_the_best_is_one_of_them():
    for algorithm, names in GRIDS.items():
        assert len(names) == len(set(names)) == 8
        assert all(PEERS[name].algorithm == algorithm for name in names)
        assert BEST[algorithm] in names


def test_a_configuration_must_set_exactly_its_own_algorithms_exploration():
    with pytest.raises(ValueError, match="action_noise is set for TD3"):
        PeerConfig("sac", action_noise=0.2, ent_coef="auto")
    with pytest.raises(ValueError, match="ent_coef is set for SAC"):
        PeerConfig("td3", action_noise=0.2, ent_coef="auto")
    with pytest.raises(ValueError, match="rewards must be one of"):
        PeerConfig("td3", rewards="dense", action_noise=0.2)
    with pytest.raises(ValueError, match="unknown peer 'td3-best'; known: td3-shipped, td3-zoo"):
        peer("td3-best")


def test_the_tuning_sets_are_their_own_goals_never_a_held_out_or_test_goal(config):
    tuning = evaluation_sets(config, "tuning")
    scored = evaluation_sets(config, "held-out")
    assert set(tuning) == {"tuning", "tuning_racetrack"} and set(scored) == {"train", "racetrack", "test",
                                                                            "test_racetrack"}
    assert (len(tuning["tuning"]), len(tuning["tuning_racetrack"])) == (config.eval.test_goals,
                                                                        config.eval.test_racetrack_goals)
    others = {case.goal for cases in scored.values() for case in cases}
    assert not others & {case.goal for cases in tuning.values() for case in cases}
    assert {TUNING_SEED, TUNING_SEED + 1, config.eval.seed, config.eval.test_seed + 1} <= reserved_seeds(config)
    with pytest.raises(ValueError, match="is the seed of an evaluation set"):
        training_case(config, TUNING_SEED)


def test_the_goal_env_convention_pays_0_on_reaching_and_ends_the_attempt_else_minus_1(config):
    env = make_training_env(config, 0, peer("td3-zoo"))
    env.reset(seed=0)
    inner = env.unwrapped
    inner.reset(options={"layout": "empty", "pose": (0.0, 0.0, 0.0), "goal": (0.5, 0.0)})
    _, reward, terminated, _, _ = inner.step(np.zeros(2, dtype=np.float32))
    assert (reward, terminated) == (0.0, True)
    inner.reset(options={"layout": "empty", "pose": (0.0, 0.0, 0.0), "goal": (4.0, 0.0)})
    _, reward, terminated, _, _ = inner.step(np.zeros(2, dtype=np.float32))
    assert (reward, terminated) == (-1.0, False)
    env.close()


@pytest.mark.parametrize("name", ["td3-net64", "sac-net64"])
@pytest.mark.slow
def test_relabelled_transitions_earn_0_or_minus_1_and_a_relabelled_success_does_not_end_the_episode(config, name):
    """Under 0 / -1, HER's relabelled successes keep their stored episode end (not done) and earn 0: staying
    on the goal costs nothing, and no target can exceed 0."""
    learner = peer(name)
    env = make_training_env(config, 1, learner)
    model = make_model(env, learner, seed=1)
    assert (model.gamma, model.batch_size, model.replay_buffer.n_sampled_goal) == (0.95, 256, 4)
    model.learn(total_timesteps=400)
    samples = model.replay_buffer.sample(2000)
    rewards = samples.rewards.numpy()[:, 0]
    dones = samples.dones.numpy()[:, 0]
    next_achieved = samples.next_observations["achieved_goal"].numpy()
    desired = samples.observations["desired_goal"].numpy()
    assert set(np.unique(rewards)) <= {0.0, -1.0}
    reached = np.hypot(*(next_achieved - desired).T) <= config.game.success_radius
    assert np.array_equal(rewards, np.where(reached, 0.0, -1.0).astype(np.float32))
    real = int(round((1 - model.replay_buffer.her_ratio) * 2000))  # SB3 puts the real samples first
    relabelled_successes = (rewards[real:] == 0.0)
    assert relabelled_successes.any() and (dones[real:][relabelled_successes] == 0).any()
    assert np.all(rewards[:real][dones[:real] == 1] == 0.0)  # a real attempt ends only on success
    env.close()


def _rows(scores):
    return [{"tuning_success_rate": value, "env_steps": 100 * k, "tuning_racetrack_success_rate": 0.5}
            for k, value in enumerate(scores, 1)]


def test_a_runs_score_is_its_last_three_evaluations_and_the_first_best_wins():
    assert score(_rows([0.9, 0.1, 0.2, 0.3])) == pytest.approx(0.2)
    assert score(_rows([0.4])) == pytest.approx(0.4)
    assert winner({"a": 0.5, "b": 0.7, "c": 0.7}) == "b"
    with pytest.raises(ValueError, match="no evaluation"):
        score([])


def test_best_names_the_winner_of_the_committed_tuning_runs():
    out = peer_tuning.Path(peer_tuning.DEFAULT_OUT)
    for algorithm, names in GRIDS.items():
        if all((out / f"{name}.csv").exists() for name in names):
            assert BEST[algorithm] == results(out, [algorithm])[algorithm]["winner"]
        else:
            assert BEST[algorithm] == names[0]


@pytest.mark.slow
def test_a_short_tuning_commits_each_run_reports_the_winner_and_resumes_without_rerunning(tmp_path, monkeypatch,
                                                                                           capsys):
    pytest.importorskip("stable_baselines3")
    monkeypatch.setattr(peer_tuning, "GRIDS", {"td3": ("td3-net64",), "sac": ("sac-net64",)})
    out, work = tmp_path / "out", tmp_path / "work"
    arguments = ["--minutes", "0.05", "--out", str(out), "--work", str(work)]
    assert tuning_main(arguments) == 0
    for name in ("td3-net64", "sac-net64"):
        rows = peer_tuning.read_rows(out / f"{name}.csv")
        assert rows and all(math.isfinite(float(row["tuning_success_rate"])) for row in rows)
        assert "success_rate" not in rows[0] and "test_success_rate" not in rows[0]
        assert json.loads((out / f"{name}.json").read_text())["budget"] == {"minutes": 0.05, "seed": 0,
                                                                           "amtc_preset": "default"}
    report = json.loads((out / "tuning.json").read_text())["summary"]
    for algorithm, name in (("td3", "td3-net64"), ("sac", "sac-net64")):
        rows = peer_tuning.read_rows(out / f"{name}.csv")
        assert report[algorithm]["winner"] == name
        assert report[algorithm]["runs"][name]["score"] == pytest.approx(score(rows))
    before = (out / "tuning.md").read_text()
    (work / "td3-net64.csv").unlink()
    assert tuning_main(arguments) == 0
    assert not (work / "td3-net64.csv").exists() and (out / "tuning.md").read_text() == before
    capsys.readouterr()
    assert tuning_main(["--minutes", "0.1", "--out", str(out), "--work", str(work)]) == 2
    assert "ran on another budget" in capsys.readouterr().err
