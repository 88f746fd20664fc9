"""The teachers' pictures: drawn from a tiny run folder of hand-written trials, with known curves."""

import pytest

from amtc.runs.config import load_config, save_config
from amtc.runs.run_dir import TRIAL_COLUMNS, TrialsWriter
from benchmarks.study.plot_teachers import binned, main, read_trials

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def run_dir(tmp_path):
    """Two teachers, 8 episodes: teacher 0's goals 1 m ahead, always reached; teacher 1's 3 m to
    the left, reached in the first four episodes only. A torn last line, as a kill leaves."""
    folder = tmp_path / "run"
    folder.mkdir()
    save_config(load_config("smoke", ["game.n_teachers=2", "game.goals_per_teacher=1"]), folder / "config.yaml")
    writer = TrialsWriter(folder / "trials.csv")
    for episode in range(1, 9):
        writer.append([{**dict.fromkeys(TRIAL_COLUMNS, 0), "episode": episode, "env_steps": 100 * episode,
                        "teacher": k, "trial": k, "goal_x": 1.0 - k, "goal_y": 3.0 * k, "goal_distance": 1.0 + 2 * k,
                        "success": int(k == 0 or episode <= 4)} for k in (0, 1)])
    with open(folder / "trials.csv", "a") as file:
        file.write("9,900,0")
    return folder


def test_curves_are_the_binned_means_of_each_teacher(run_dir):
    trials = read_trials(run_dir)
    assert len(trials["episode"]) == 16
    far = binned(trials, 4, teacher=1)
    assert far.episode.tolist() == [2.5, 6.5] and far.trials.tolist() == [4, 4]
    assert far.goal_distance.tolist() == [3.0, 3.0] and far.success.tolist() == [1.0, 0.0]
    pooled = binned(trials, 4)
    assert pooled.goal_distance.tolist() == [2.0, 2.0] and pooled.success.tolist() == [1.0, 0.5]


def test_both_figures_are_drawn_and_a_folder_without_trials_is_a_clean_error(run_dir, tmp_path, capsys):
    out = tmp_path / "figures" / "teachers.png"
    assert main([str(run_dir), "--out", str(out), "--bin", "2"]) == 0
    printed = capsys.readouterr().out.split()
    for path in (out, out.with_name("teachers_curves.png")):
        assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 10_000
        assert str(path) in printed
    assert main([str(run_dir)]) == 0 and (run_dir / "teacher_goals.png").is_file()
    assert main([str(tmp_path / "nothing")]) == 2
    assert "trials.csv not found" in capsys.readouterr().err
