"""The start-noise curve's report: which runs it reads, the figure it gives each, what it refuses."""

import csv

import pytest

from amtc.runs.config import load_config, save_config
from amtc.runs.run_dir import metric_columns
from benchmarks.learning import start_noise


def write_run(folder, noise, held_out, episodes=(40, 80, 120)):
    """A run of the default with ``game.start_noise=noise``, 120 episodes long, one evaluation
    per episode of ``episodes``: finished when they reach 120."""
    folder.mkdir(parents=True)
    config = load_config("default", [f"game.start_noise={noise}", "episodes=120"])
    save_config(config, folder / "config.yaml")
    columns = metric_columns(config.game.n_teachers)
    with open(folder / "metrics.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=columns)
        writer.writeheader()
        for episode, success in zip(episodes, held_out):
            writer.writerow({**{c: "" for c in columns}, "episode": episode, "env_steps": 100 * episode,
                             "success_rate": success, "test_success_rate": success / 2,
                             "racetrack_success_rate": 0.5})


@pytest.fixture
def folders(tmp_path):
    exact, results = tmp_path / "arena", tmp_path / "noise"
    for seed in (0, 1, 7):
        write_run(exact / "1x4" / f"seed{seed}", 0.0, [0.2, 0.6, 0.8])
    for noise in start_noise.NOISE[1:]:
        write_run(results / start_noise.condition(noise) / "seed0", noise, [0.1, 0.3, 0.5])
    write_run(results / start_noise.condition(0.1) / "seed1", 0.1, [0.1, 0.2], episodes=(40, 80))
    return exact, results


def test_each_level_reads_its_finished_runs_of_the_seeds_asked_and_names_the_rest(folders):
    exact, results = folders
    runs, missing = start_noise.read_runs(results, [0, 1], exact)
    assert {noise: [run.seed for run in chosen] for noise, chosen in runs.items()} == {
        0.0: [0, 1], 0.1: [0], 0.25: [0], 0.5: [0]}
    assert missing == ["1x4+start_noise=0.1 seed 1 (unfinished)", "1x4+start_noise=0.25 seed 1 (missing)",
                       "1x4+start_noise=0.5 seed 1 (missing)"]
    row = start_noise.table(runs).splitlines()[3]
    assert row.startswith("| 0.1 | 0 | 0.30 | 0.30 | 0.15 | 0.15 | 0.50 | 0.50 |"), row


def test_a_run_trained_at_another_noise_than_its_folder_says_is_refused(folders):
    exact, results = folders
    write_run(results / start_noise.condition(0.25) / "seed1", 0.5, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match=r"start_noise=0.25/seed1 ran start_noise 0.5, expected 0.25"):
        start_noise.read_runs(results, [0, 1], exact)


def test_the_report_writes_its_table_and_figure_and_exits_1_while_runs_are_missing(folders):
    exact, results = folders
    argv = ["--results", str(results), "--exact-resets", str(exact)]
    assert start_noise.main([*argv, "--seeds", "0"]) == 0
    assert (results / "start_noise.png").stat().st_size > 0
    assert "| 0.5 | 0 | 0.30 | 0.30 |" in (results / "start_noise.md").read_text()
    assert start_noise.main([*argv, "--seeds", "0-1"]) == 1
    assert "Not yet in: 1x4+start_noise=0.1 seed 1 (unfinished)" in (results / "start_noise.md").read_text()
