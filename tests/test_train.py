import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from amtc.experiment.cli import train_main as main
from amtc.experiment.train import train
from amtc.runs.config import load_config
from amtc.runs.run_dir import HARD_COLUMNS, TEST_COLUMNS, TIME_COLUMNS, metric_columns

REPO = Path(__file__).resolve().parent.parent
DETERMINISTIC = [c for c in metric_columns(1) if c not in TIME_COLUMNS]


def read_rows(path):
    with open(path / "metrics.csv", newline="") as file:
        return list(csv.DictReader(file))


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "smoke"
    result = subprocess.run(
        [sys.executable, "-m", "amtc.train", "--config", "smoke", "--out", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return out


@pytest.mark.slow
def test_smoke_preset_trains_end_to_end_through_the_cli(smoke_run):
    rows = read_rows(smoke_run)
    assert rows and list(rows[0]) == metric_columns(1)
    last = rows[-1]
    assert int(last["episode"]) >= 4
    assert int(last["gradient_steps"]) > 0
    assert last["loss_student_critic"] != "" and last["loss_teacher_critic"] != ""
    assert last["loss_bc"] != ""
    assert int(last["env_steps"]) == int(last["teacher_env_steps"]) + int(last["student_env_steps"])
    assert 0.0 <= float(last["success_rate"]) <= 1.0
    assert (smoke_run / "config.yaml").is_file()
    assert list((smoke_run / "checkpoints").glob("episode_*.pt"))
    assert list((smoke_run / "tensorboard").rglob("events.*"))


@pytest.mark.slow  # the smoke run through the command line, a subprocess
def test_same_seed_same_metrics(smoke_run, tmp_path, caplog):
    with caplog.at_level("INFO", logger="amtc.train"):
        again, finished = train(load_config("smoke"), tmp_path / "again")
    assert finished
    first = [{k: row[k] for k in DETERMINISTIC} for row in read_rows(smoke_run)]
    second = [{k: row[k] for k in DETERMINISTIC} for row in read_rows(again)]
    assert first == second
    split = [record.getMessage() for record in caplog.records if record.getMessage().startswith("time ")]
    assert len(split) == 1 and all(f"{phase} " in split[0] for phase in ("collect", "store", "update", "eval"))


@pytest.mark.slow  # the smoke run through the command line, a subprocess
def test_rows_record_where_the_time_went(smoke_run):
    rows = read_rows(smoke_run)
    phases = [column for column in TIME_COLUMNS if column != "wall_time"]
    previous = dict.fromkeys(phases, 0.0)
    for row in rows:
        times = {phase: float(row[phase]) for phase in phases}
        assert all(times[phase] >= previous[phase] for phase in phases), "the time columns are cumulative"
        assert sum(times.values()) <= float(row["wall_time"]) + 1e-3
        previous = times
    assert float(rows[-1]["collect_time"]) > 0 and float(rows[-1]["update_time"]) > 0
    assert float(rows[-1]["eval_time"]) > 0


@pytest.mark.slow  # the smoke run through the command line, a subprocess
def test_existing_run_is_not_overwritten(smoke_run, capsys):
    before = (smoke_run / "metrics.csv").read_bytes()
    assert main(["--config", "smoke", "--out", str(smoke_run)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert (smoke_run / "metrics.csv").read_bytes() == before


def test_bad_override_is_an_error_naming_the_key(tmp_path, capsys):
    assert main(["--config", "smoke", "--out", str(tmp_path / "x"), "td3.batchsize=3"]) == 2
    assert "batchsize" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow  # the smoke run through the command line, a subprocess
def test_evaluate_cli_reports_the_last_checkpoint(smoke_run, capsys):
    from amtc.experiment.cli import evaluate_main

    assert evaluate_main([str(smoke_run)]) == 0
    table = capsys.readouterr().out
    last = read_rows(smoke_run)[-1]
    held_out_line = next(line for line in table.splitlines() if line.startswith("| held-out |"))
    assert f"| {float(last['success_rate']):.3f} | {float(last['final_distance']):.2f} |" in held_out_line


def test_evaluate_cli_names_a_missing_run(tmp_path, capsys):
    from amtc.experiment.cli import evaluate_main

    assert evaluate_main([str(tmp_path / "nothing")]) == 2
    assert "not found" in capsys.readouterr().err


@pytest.mark.parametrize("preset", ["1-teacher", "2-teacher", "4-teacher", "no-curriculum", "no-bc",
                                    "random-teacher", "trace-bc"])
def test_every_paper_preset_builds_its_agents(preset):
    from amtc.experiment.builders import make_agents

    config = load_config(preset)
    agents = make_agents(config, torch.device("cpu"))
    learning_teachers = config.game.n_teachers if config.game.curriculum == "teachers" else 0
    assert sorted(agents) == sorted([f"teacher_{k}" for k in range(learning_teachers)] + ["student"])
    bc = agents["student"].bc_loss
    assert (bc is not None) == (config.bc.weight > 0)


@pytest.mark.slow
def test_random_teachers_never_learn_and_the_student_clones_their_traces(tmp_path):
    out, finished = train(load_config("smoke", ["game.curriculum=random", "bc.target=trace", "episodes=6"]),
                          tmp_path / "random")
    metrics = read_rows(out)
    assert finished
    assert all(row["loss_teacher_critic"] == "" and row["loss_teacher_actor"] == "" for row in metrics)
    assert any(row["loss_bc"] != "" for row in metrics)


@pytest.mark.slow
def test_the_student_can_take_more_gradient_steps_than_the_teachers(tmp_path):
    from amtc.experiment.checkpoint import load_checkpoint
    from amtc.runs.run_dir import RunDir

    config = load_config("smoke", ["td3.gradient_steps=2", "td3.student_gradient_steps=6", "episodes=3"])
    out, _ = train(config, tmp_path / "run")
    run = RunDir.open(out, read_only=True)
    updates = {group: state["num_updates"] for group, state in load_checkpoint(run).data["agents"].items()}
    run.close()
    assert updates["teacher_0"] > 0 and updates["student"] == 3 * updates["teacher_0"]
    rows = read_rows(out)
    assert int(rows[-1]["gradient_steps"]) == updates["student"] + updates["teacher_0"]


def test_network_and_eval_options_reach_the_agents_and_the_held_out_goals():
    from amtc.experiment.builders import make_agents, make_eval_sets

    config = load_config("smoke", ["network.car_frame=true", "network.map_pool=3", "network.kernels=[5,3]",
                                   "network.strides=[2,2]", "eval.max_goal_distance=4.5"])
    agents = make_agents(config, torch.device("cpu"))
    for agent in agents.values():
        assert agent.actor.module.encoder.car_frame
        assert agent.actor.module.encoder.map_pool == 3
    egocentric = make_agents(load_config("smoke", ["network.egocentric=true"]),
                             torch.device("cpu"))
    assert egocentric["student"].actor.module.encoder.egocentric
    assert not egocentric["teacher_0"].actor.module.encoder.egocentric
    for cases in make_eval_sets(config).values():
        assert all(2.0 <= case.distance <= 4.5 for case in cases)


def test_help_lists_every_config_key(capsys):
    from amtc.runs.config import config_to_dict

    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for section, values in config_to_dict(load_config(None)).items():
        for key in values if isinstance(values, dict) else [None]:
            name = section if key is None else f"{section}.{key}"
            assert f"  {name}=" in text, name


def test_overrides_may_come_before_between_and_after_the_options(tmp_path, capsys):
    """``--config smoke episodes=3 --out DIR seed=1``: every override is read, wherever it is."""
    out = tmp_path / "x"
    assert main(["--config", "smoke", "episodes=3", "--out", str(out), "td3.batchsize=3"]) == 2
    assert "batchsize" in capsys.readouterr().err
    assert not out.exists()


# The test set and the trials log -----------------------------------------------------------------


def read_trials(path):
    with open(path / "trials.csv", newline="") as file:
        return list(csv.DictReader(file))


@pytest.mark.slow  # the smoke run through the command line, a subprocess
def test_the_test_sets_are_written_in_columns_of_their_own(smoke_run):
    """Every row has the test figures, and they are of other goals than the held-out ones."""
    rows = read_rows(smoke_run)
    for row in rows:
        assert all(row[column] != "" for column in TEST_COLUMNS)
    assert any(row["test_final_distance"] != row["final_distance"] for row in rows)
    assert any(row["test_racetrack_final_distance"] != row["racetrack_final_distance"] for row in rows)


@pytest.mark.slow  # the smoke run through the command line, a subprocess
def test_the_test_sets_change_no_training_number(smoke_run, tmp_path):
    """Without the test sets a run writes the same rows (but for the test columns, left empty)
    and the same trials: evaluating them draws nothing that training draws."""
    out, _ = train(load_config("smoke", ["eval.test_goals=0", "eval.test_racetrack_goals=0", "episodes=2"]),
                   tmp_path / "no-test")
    without = read_rows(out)
    assert all(row[column] == "" for row in without for column in TEST_COLUMNS)
    same = [c for c in DETERMINISTIC if c not in (*TEST_COLUMNS, *HARD_COLUMNS)]
    last = int(without[-1]["episode"])
    with_test = [row for row in read_rows(smoke_run) if int(row["episode"]) <= last]
    assert [{c: row[c] for c in same} for row in without] == [{c: row[c] for c in same} for row in with_test]
    assert read_trials(out) == [row for row in read_trials(smoke_run) if int(row["episode"]) <= last]


@pytest.mark.slow  # the smoke run through the command line, a subprocess
def test_trials_csv_has_every_trial_of_every_finished_episode(smoke_run):
    config = load_config("smoke")
    game = config.game
    trials = read_trials(smoke_run)
    finished = int(read_rows(smoke_run)[-1]["episode"])
    assert len(trials) == finished * game.goals_per_episode
    assert [(int(t["episode"]), int(t["trial"])) for t in trials] == [
        (episode, trial) for episode in range(1, finished + 1) for trial in range(game.goals_per_episode)]
    assert all(int(t["teacher"]) == int(t["trial"]) // game.goals_per_teacher for t in trials)
    steps = [int(t["env_steps"]) for t in trials]
    assert steps == sorted(steps) and steps[-1] <= int(read_rows(smoke_run)[-1]["env_steps"])
    for t in trials:
        success = t["success"] == "1"
        assert float(t["student_reward"]) == (game.student_success_reward if success else game.student_failure_reward)
        assert float(t["teacher_reward"]) == (game.teacher_success_reward if success else game.teacher_failure_reward)
        assert (float(t["final_distance"]) <= game.success_radius + 1e-4) == success
        assert 1 <= int(t["student_steps"]) <= game.student_steps
        assert int(t["student_steps"]) == game.student_steps or success
        assert math.hypot(float(t["goal_x"]), float(t["goal_y"])) == pytest.approx(float(t["goal_distance"]), abs=1e-3)
    assert {t["success"] for t in trials} == {"0", "1"}, "the smoke run has hits and misses"


@pytest.mark.slow  # the smoke run through the command line, a subprocess
def test_the_run_ends_with_the_harder_set_and_every_attempt_of_its_last_evaluation(smoke_run):
    """The harder set is evaluated once, in the last row; ``final_attempts.csv`` holds every attempt
    of that evaluation, and its rows give the row's success rates."""
    config = load_config("smoke")
    rows = read_rows(smoke_run)
    assert all(row[column] == "" for row in rows[:-1] for column in HARD_COLUMNS)
    assert all(rows[-1][column] != "" for column in HARD_COLUMNS)
    with open(smoke_run / "final_attempts.csv", newline="") as file:
        attempts = list(csv.DictReader(file))
    sizes = {"train": config.eval.train_goals, "racetrack": config.eval.racetrack_goals,
             "test": config.eval.test_goals, "test_racetrack": config.eval.test_racetrack_goals,
             "hard": config.eval.hard_goals}
    assert [row["set"] for row in attempts] == [name for name, n in sizes.items() for _ in range(n)]
    for name in sizes:
        mine = [row for row in attempts if row["set"] == name]
        column = "success_rate" if name == "train" else f"{name}_success_rate"
        assert float(rows[-1][column]) == pytest.approx(sum(int(row["success"]) for row in mine) / len(mine))
        limit = config.eval.hard_max_steps if name == "hard" else config.eval.max_steps
        assert all(1 <= int(row["steps"]) <= limit and row["collided"] in ("0", "1") for row in mine)
    hard = [row for row in attempts if row["set"] == "hard"]
    assert all(config.eval.hard_min_distance - 1e-3 <= float(row["goal_distance"]) <= config.eval.hard_max_distance
               for row in hard)
