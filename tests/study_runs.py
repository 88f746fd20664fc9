"""Made-up committed runs of the study, as the sweep leaves them in its results folder: the
condition's real config, a metrics table whose success rises linearly to a chosen final value,
and a ``command.txt`` naming a commit."""

import csv
from pathlib import Path

from amtc.runs.config import save_config
from amtc.runs.run_dir import metric_columns
from amtc.runs.sections import Config
from benchmarks.study.committed import COMMAND_FILE, Source, command_text
from benchmarks.study.conditions import study_condition
from benchmarks.study.sweep import plan

COMMIT = "a" * 40
TRAINER = "f" * 40
"""The trainer fingerprint the made-up runs keep (their commits are not in this repository)."""
EVERY = 40


def write_run_files(folder: Path, config: Config, final: float, *, seed: int = 0, last_episode: int | None = None,
                    reward: float | None = None, hard: float | None = None) -> None:
    """A run's ``config.yaml`` and ``metrics.csv``, rows every 40 episodes up to the config's
    episodes (or ``last_episode``, to make an unfinished one). Test success ends at ``final``,
    held-out success at ``final - 0.1``, the student's reward at ``reward`` (default ``5 *
    final``), the harder set (``hard``, None: never evaluated) on the last row only; a condition
    without teachers takes 360 env steps an episode, else 600. Odd seeds have their rows an
    episode late, as lock-step games leave them."""
    folder.mkdir(parents=True, exist_ok=True)
    save_config(config, folder / "config.yaml")
    per_episode = 360 if config.game.curriculum == "none" else 600
    end = config.episodes if last_episode is None else last_episode
    columns = metric_columns(config.game.n_teachers)
    with open(folder / "metrics.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=columns)
        writer.writeheader()
        for planned in range(EVERY, end + 1, EVERY):
            episode = planned + seed % 2  # the games end in lock-step: some rows land an episode late
            share = planned / config.episodes
            writer.writerow({**{c: "" for c in columns}, "episode": episode, "env_steps": per_episode * episode,
                             "wall_time": 1.5 * episode, "test_success_rate": final * share,
                             "test_racetrack_success_rate": final * share / 2,
                             "success_rate": (final - 0.1) * share, "racetrack_success_rate": final * share / 3,
                             "student_reward_last100": (5 * final if reward is None else reward) * share,
                             "hard_success_rate": hard if hard is not None and planned + EVERY > end else ""})


def write_study_run(results: Path, condition: str, seed: int, final: float, *, commit: str | None = COMMIT,
                    dirty: bool = False, last_episode: int | None = None, reward: float | None = None,
                    hard: float | None = None, trainer: str | None = TRAINER) -> Path:
    """One committed run of the study under ``results/CONDITION/seedK`` (``write_run_files``),
    with its ``command.txt``."""
    job, = plan(results.parent / "out", [study_condition(condition)], [seed], [], results=results)
    write_run_files(job.results, job.config(), final, seed=seed, last_episode=last_episode, reward=reward, hard=hard)
    (job.results / COMMAND_FILE).write_text(command_text(job, Source(commit, dirty, trainer)))
    return job.results
