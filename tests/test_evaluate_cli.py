"""``python -m amtc.evaluate`` and what a first run shows: the same figures as metrics.csv, a run
folder left untouched, your own layout, clean errors, captioned GIFs, a readable training log."""

import csv
import logging
import re
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from tensordict import TensorDict

from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.envs.rendering import OBSTACLE, to_pixels
from amtc.experiment.builders import make_eval_sets
from amtc.experiment.checkpoint import load_student
from amtc.experiment.cli import evaluate_main, setup_logging
from amtc.experiment.pretrained import export_student, pretrained
from amtc.runs.files import UserError
from amtc.runs.run_dir import RunDir

pytestmark = pytest.mark.slow  # subprocesses and whole runs: not in the quick lane (-m "not slow")

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """A smoke run through the command line, with its progress bar on: (run folder, stderr)."""
    out = tmp_path_factory.mktemp("runs") / "smoke"
    result = subprocess.run(
        [sys.executable, "-m", "amtc.train", "--config", "smoke", "--out", str(out),
         "log.progress_bar=true"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result.stdout + result.stderr


def last_row(run: Path) -> dict:
    with open(run / "metrics.csv", newline="") as file:
        return list(csv.DictReader(file))[-1]


def table_row(text: str, name: str) -> list[str]:
    line = next(line for line in text.splitlines() if line.startswith(f"| {name} |"))
    return [cell.strip() for cell in line.strip("|").split("|")]


def listing(folder: Path) -> list[tuple]:
    """Every file and folder under ``folder`` with its size, mode and modification time."""
    entries = []
    for path in sorted(folder.rglob("*")):
        info = path.lstat()
        entries.append((str(path.relative_to(folder)), info.st_size, info.st_mode, info.st_mtime_ns))
    return entries


# Training's output -----------------------------------------------------------------------------


def test_a_finished_run_says_where_it_is_what_it_keeps_and_how_to_look_at_it(smoke):
    run, output = smoke
    kept = sorted((run / "checkpoints").glob("episode_*.pt"))
    megabytes = sum(path.stat().st_size for path in kept) / 1e6
    assert f"run written to {run}" in output
    assert f"checkpoints kept: {len(kept)} ({megabytes:.1f} MB)" in output
    assert f"python -m amtc.evaluate {run}\n" in output
    assert f"python -m amtc.evaluate {run} --gif {run / 'attempts.gif'}" in output
    assert f"tensorboard --logdir {run / 'tensorboard'}" in output


def test_log_lines_never_land_on_the_progress_bar_and_the_bar_shows_no_nan(smoke):
    _, output = smoke
    starts = [index for index in range(len(output)) if output.startswith("INFO ", index)]
    assert len(starts) >= 5, "one line per evaluation and the closing summary"
    assert all(index == 0 or output[index - 1] == "\n" for index in starts), "a log line glued to the bar"
    first_evaluation = output.index("INFO amtc.train: episode 1: held-out success")
    assert "success=-" in output[:first_evaluation]
    assert "success=nan" not in output
    assert "LazyTensorStorage" not in output and "\x1b[" not in output


def test_third_party_info_is_hidden_and_warnings_come_through_uncoloured(capsys):
    import torchrl  # noqa: F401  (torchrl installs its own handler when imported)

    third_party = logging.getLogger("torchrl")
    saved = (third_party.level, list(third_party.handlers), third_party.propagate)
    root_handlers = list(logging.getLogger().handlers)
    try:
        setup_logging(logging.INFO)
        third_party.info("Initialized LazyTensorStorage")
        third_party.warning("something to know")
        logging.getLogger("amtc.test").info("our line")
        err = capsys.readouterr().err
    finally:
        third_party.setLevel(saved[0])
        third_party.handlers[:] = saved[1]
        third_party.propagate = saved[2]
        logging.getLogger().handlers[:] = root_handlers
    assert "LazyTensorStorage" not in err
    assert "WARNING torchrl: something to know\n" in err and "\x1b[" not in err
    assert "INFO amtc.test: our line\n" in err


# Evaluating a run ------------------------------------------------------------------------------


def test_evaluate_prints_the_last_metrics_row_with_the_runs_thread_count(smoke, capsys):
    run, _ = smoke
    torch.set_num_threads(2)  # what a fresh process gets on a 2-core machine
    try:
        assert evaluate_main([str(run)]) == 0
        threads = torch.get_num_threads()
    finally:
        torch.set_num_threads(1)
    assert threads == 1, "the run's threads: 1"
    out = capsys.readouterr().out
    row = last_row(run)
    assert f"checkpoint after episode {row['episode']}" in out
    held_out, track = table_row(out, "held-out"), table_row(out, "racetrack")
    assert held_out[2:4] == [f"{float(row['success_rate']):.3f}", f"{float(row['final_distance']):.2f}"]
    assert track[2:4] == [f"{float(row['racetrack_success_rate']):.3f}",
                          f"{float(row['racetrack_final_distance']):.2f}"]
    assert "| train |" not in out
    for name, prefix in (("test", "test_"), ("test racetrack", "test_racetrack_")):
        assert table_row(out, name)[2:4] == [f"{float(row[prefix + 'success_rate']):.3f}",
                                             f"{float(row[prefix + 'final_distance']):.2f}"]


def test_evaluate_writes_nothing_in_a_read_only_copy_of_a_run(smoke, tmp_path, capsys):
    run, _ = smoke
    copy = tmp_path / "copy"
    shutil.copytree(run, copy, ignore=shutil.ignore_patterns("metrics.csv", "tensorboard", "run.lock"))
    gif = tmp_path / "attempts.gif"
    for path in [copy, *copy.rglob("*")]:
        path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    before = listing(copy)
    try:
        assert evaluate_main([str(copy), "--gif", str(gif), "--gif-attempts", "1"]) == 0
        after = listing(copy)
    finally:
        for path in [copy, *copy.rglob("*")]:
            path.chmod(path.stat().st_mode | stat.S_IWUSR)
    assert after == before
    assert not any((copy / name).exists() for name in ("metrics.csv", "tensorboard", "run.lock"))
    assert "| held-out |" in capsys.readouterr().out and gif.is_file()


@pytest.mark.parametrize("gif", ["/proc/attempts.gif", "{tmp}/folder.gif", "{tmp}/attempts.txt",
                                 "{tmp}/missing/attempts.gif"])
def test_a_bad_gif_path_is_a_clean_error_before_the_evaluation(smoke, tmp_path, capsys, gif):
    if gif.startswith("/proc") and not Path("/proc").is_dir():
        pytest.skip("no /proc here")
    (tmp_path / "folder.gif").mkdir()
    path = gif.format(tmp=tmp_path)
    assert evaluate_main([str(smoke[0]), "--gif", path]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("error: ") and "GIF" in captured.err
    assert captured.out == "", "nothing was evaluated"
    assert not Path(path).is_file()


@pytest.mark.parametrize("count", ["0", "-1", "two"])
def test_gif_attempts_must_be_a_positive_count(smoke, tmp_path, capsys, count):
    with pytest.raises(SystemExit) as exit_info:
        evaluate_main([str(smoke[0]), "--gif", str(tmp_path / "a.gif"), "--gif-attempts", count])
    assert exit_info.value.code == 2
    assert "--gif-attempts" in capsys.readouterr().err


# Your own layout -------------------------------------------------------------------------------

BOXES = "- {x: -4.0, y: 3.0, size_x: 2.0, size_y: 6.0}\n- {x: 5.0, y: -5.0, size_x: 3.0, size_y: 1.0}\n"


def test_a_layout_file_is_evaluated_and_drawn(smoke, tmp_path, capsys):
    layout, gif = tmp_path / "boxes.yaml", tmp_path / "boxes.gif"
    layout.write_text(BOXES)
    args = [str(smoke[0]), "--layout", str(layout), "--goals", "3", "--seed", "4", "--max-steps", "12",
            "--min-distance", "2.5", "--max-distance", "8", "--gif", str(gif)]
    assert evaluate_main(args) == 0
    out = capsys.readouterr().out
    assert table_row(out, "boxes.yaml")[1] == "3"
    assert "| held-out |" not in out
    with Image.open(gif) as image:
        assert image.n_frames == 3 * (12 // 2 + 1), "three attempts of 12 steps, a frame every 2"
        frame = np.asarray(image.convert("RGB"))
    for x, y in ((-4.0, 3.0), (5.0, -5.0)):
        column, row = (int(v) for v in to_pixels(x, y))
        assert tuple(frame[row, column]) == OBSTACLE, "the file's boxes are in the arena"


# Free cells with a margin of 1 m: two 3 x 3 m squares in the top-left corner, split by a thin wall.
# Points 4.3-6 m apart lie on either side of it, so no goal is reachable.
SPLIT_POCKETS = """
- {x: 0.0, y: -2.5, size_x: 22.0, size_y: 17.0}
- {x: 5.2, y: 8.5, size_x: 11.6, size_y: 5.0}
- {x: -5.8, y: 8.5, size_x: 0.4, size_y: 5.0}
"""


@pytest.mark.parametrize("text, message", [
    ("- {x: 10.5, y: 0.0, size_x: 2.0, size_y: 2.0}\n", "box 1 .* reaches outside the arena"),
    ("- {x: 0.0, y: 0.0, size_x: 1, size_y: 1}\n- {x: 0.0, y: 30.0, size_x: 1, size_y: 1}\n",
     "box 2 .* reaches outside the arena"),
    ("- {x: 0.0, y: 0.0, size_x: 0.0, size_y: 2.0}\n", "must be positive"),
    ("- {x: 0.0, y: 0.0, size_x: two, size_y: 2.0}\n", "size_x must be a finite number"),
    ("- {x: 0.0, y: [1.0, size_x: 2.0}\n", "not valid YAML"),
    ("- {x: 0.0, y: 0.0, x: 1.0, size_x: 2.0, size_y: 2.0}\n", "duplicate key 'x'"),
    ("- {x: 0.0, y: 0.0, size: 2.0}\n", "missing keys"),
    ("x: 1.0\n", "list of boxes"),
    ("- {x: 0.0, y: 0.0, size_x: 21.8, size_y: 21.8}\n", "no room"),
    (None, "layout file not found"),
])
def test_a_bad_layout_file_is_a_clean_error(smoke, tmp_path, capsys, text, message):
    layout = tmp_path / "layout.yaml"
    if text is not None:
        layout.write_text(text)
    assert evaluate_main([str(smoke[0]), "--layout", str(layout)]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("error: layout file ") and str(layout) in captured.err
    assert re.search(message, captured.err), captured.err
    assert captured.out == ""


def test_a_layout_with_no_reachable_goal_is_a_clean_error(smoke, tmp_path, capsys):
    layout = tmp_path / "pockets.yaml"
    layout.write_text(SPLIT_POCKETS)
    args = [str(smoke[0]), "--layout", str(layout), "--min-distance", "4.3", "--max-distance", "6"]
    assert evaluate_main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: layout file ") and "no reachable goal" in err


@pytest.mark.parametrize("args, message", [
    (["--goals", "3"], "--goals need --layout"),
    (["--layout", "{layout}", "--min-distance", "0.5"], "must exceed the run's success radius"),
    (["--layout", "{layout}", "--min-distance", "4", "--max-distance", "3"], "must exceed --min-distance"),
])
def test_layout_options_are_checked(smoke, tmp_path, capsys, args, message):
    layout = tmp_path / "boxes.yaml"
    layout.write_text(BOXES)
    assert evaluate_main([str(smoke[0]), *(a.format(layout=layout) for a in args)]) == 2
    assert message in capsys.readouterr().err




# A run's student, exported as a pretrained one ----------------------------------------------------


def test_an_exported_student_acts_as_the_checkpoint_and_records_its_run(smoke, tmp_path):
    run, _ = smoke
    export_student(run, "smoke-student", commit="abc123", command="python -m amtc.train --config smoke",
                   folder=tmp_path)
    student = pretrained("smoke-student", folder=tmp_path)
    row = last_row(run)
    assert student.info["commit"] == "abc123" and student.info["episode"] == int(row["episode"])
    assert student.held_out_success == float(row["success_rate"])
    assert student.info["success"]["racetrack"] == float(row["racetrack_success_rate"])
    checkpoint_size = min(path.stat().st_size for path in (run / "checkpoints").glob("*.pt"))
    assert (tmp_path / "smoke-student.pt").stat().st_size < checkpoint_size / 5, "the actor alone"

    checkpoint, _ = load_student(RunDir.open(run, read_only=True), torch.device("cpu"))
    case = make_eval_sets(student.config)["train"][0]
    env = GoalReachingEnv(layout=student.config.game.layout, max_steps=5)
    observation, _ = env.reset(seed=0, options={"layout": case.layout, "pose": case.start, "goal": case.goal})
    env.close()
    batch = TensorDict({key: torch.from_numpy(value[None]) for key, value in observation.items()}, batch_size=[1])
    expected = checkpoint.actor(batch).get("action")[0].detach().numpy()
    np.testing.assert_array_equal(student(observation), expected)
    np.testing.assert_array_equal(student({key: value[None] for key, value in observation.items()}), expected[None])

    with pytest.raises(UserError, match="no pretrained student 'missing'.*smoke-student"):
        pretrained("missing", folder=tmp_path)
    with pytest.raises(UserError, match="name"):
        export_student(run, "../elsewhere", commit="abc123", command="-", folder=tmp_path)
