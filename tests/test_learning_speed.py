"""benchmarks.learning.learning_speed: the threshold and ratio figures, and a short real run of the harness."""

import csv
import json

import pytest
from PIL import Image

from benchmarks.learning.learning_speed import (
    AMTC,
    SB3,
    Point,
    first_reaching,
    main,
    markdown,
    ratio_line,
    read_curve,
    summarise,
)


def curve(*points):
    """Points from (wall_time, env_steps, success) triples."""
    return [Point(float(t), int(steps), float(success), None) for t, steps, success in points]


def test_first_reaching_takes_the_first_evaluation_at_or_above_the_threshold():
    points = curve((60, 1000, 0.1), (120, 2000, 0.5), (180, 3000, 0.3), (240, 4000, 0.79),
                   (300, 5000, 0.8), (360, 6000, 0.9))
    assert first_reaching(points, 0.5) == points[1]  # equal counts; the later dip does not undo it
    assert first_reaching(points, 0.8) == points[4]  # 0.79 is not 0.8
    assert first_reaching(points, 0.95) is None
    assert first_reaching([], 0.5) is None


def test_the_ratio_is_amtcs_time_to_sb3s_final_success_over_sb3s_time():
    amtc = curve((60, 9000, 0.2), (240, 40000, 0.62), (300, 50000, 0.4), (600, 90000, 0.9))
    sb3 = curve((100, 5000, 0.3), (400, 20000, 0.7), (600, 30000, 0.6))
    summary = summarise({AMTC: amtc, SB3: sb3})
    ratio = summary["amtc_time_to_sb3_final"]
    assert ratio == {"sb3_final_success": 0.6, "sb3_wall_time": 600.0, "amtc_wall_time": 240.0, "ratio": 0.4}
    assert summary[SB3]["final"]["success"] == 0.6 and summary[SB3]["best_success"] == 0.7
    assert summary[SB3]["reached"]["0.5"]["wall_time"] == 400.0 and summary[SB3]["reached"]["0.8"] is None
    assert summary[AMTC]["reached"]["0.8"] == {"wall_time": 600.0, "env_steps": 90000, "success": 0.9,
                                               "racetrack": None, "student_env_steps": None}
    assert "Ratio: 0.40" in ratio_line(ratio, 600.0)

    never = summarise({AMTC: curve((60, 9000, 0.2), (600, 90000, 0.5)), SB3: sb3})
    assert never["amtc_time_to_sb3_final"]["ratio"] is None
    assert "Ratio: not reached" in ratio_line(never["amtc_time_to_sb3_final"], 600.0)


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _table(text, heading):
    """The body rows of the first table after ``heading``, as lists of cells."""
    lines = text[text.index(heading):].splitlines()
    rows = [line for line in lines if line.startswith("| ")]
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[1:]]


def test_a_short_run_writes_the_table_figure_and_raw_data_and_they_agree(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "results"
    code = main(["--minutes", "0.2", "--seed", "3", "--out", str(out), "--amtc-config", "smoke",
                 "--sb3-eval-every-steps", "100", "--sb3-eval-every-seconds", "4", "episodes=100000"])
    assert code == 0
    names = ["learning_speed.md", "learning_speed.png", "learning_speed.json", "learning_speed_amtc.csv",
             "learning_speed_sb3.csv", "learning_speed_amtc_config.yaml"]
    assert all((out / name).is_file() for name in names)
    assert Image.open(out / "learning_speed.png").size[0] > 500
    amtc, sb3 = _rows(out / "learning_speed_amtc.csv"), _rows(out / "learning_speed_sb3.csv")
    assert amtc and sb3
    assert "seed: 3" in (out / "learning_speed_amtc_config.yaml").read_text()

    text = (out / "learning_speed.md").read_text()
    every = _table(text, "## Every evaluation")
    expected = [["amtc", f"{float(r['wall_time']):.1f}", f"{r['env_steps']} ({r['student_env_steps']})",
                 f"{float(r['success_rate']):.2f}", f"{float(r['racetrack_success_rate']):.2f}"] for r in amtc]
    expected += [["SB3 TD3 + HER", f"{float(r['wall_time']):.1f}", r["env_steps"],
                  f"{float(r['success_rate']):.2f}", f"{float(r['racetrack_success_rate']):.2f}"] for r in sb3]
    assert every == expected

    summary_rows = _table(text, "| learner | evaluations")
    for cells, rows in zip(summary_rows[:2], (amtc, sb3)):
        last = rows[-1]
        assert cells[1] == str(len(rows))
        assert cells[2] == f"{float(last['success_rate']):.2f}"
        assert cells[3] == f"{max(float(r['success_rate']) for r in rows):.2f}"
        assert cells[5].startswith(f"{float(last['wall_time']):.1f} s / {last['env_steps']}")
        for threshold, cell in zip((0.5, 0.8), cells[6:8]):
            hit = next((r for r in rows if float(r["success_rate"]) >= threshold), None)
            assert cell == "not reached" if hit is None else cell.startswith(f"{float(hit['wall_time']):.1f} s /")

    figures = json.loads((out / "learning_speed.json").read_text())
    curves = {AMTC: read_curve(out / "learning_speed_amtc.csv"), SB3: read_curve(out / "learning_speed_sb3.csv")}
    assert figures["summary"] == json.loads(json.dumps(summarise(curves)))
    assert markdown(curves, figures["summary"], figures["record"]) == text


@pytest.mark.parametrize("arguments, message", [(["--minutes", "0"], "--minutes must be positive"),
                                                (["--amtc-config", "no-such-preset"], "no-such-preset")])
def test_bad_arguments_are_refused_before_anything_runs(arguments, message, tmp_path, capsys):
    out = tmp_path / "results"
    assert main([*arguments, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_an_output_path_that_is_a_file_is_refused_and_kept(tmp_path, capsys):
    target = tmp_path / "results"
    target.write_text("keep me")
    assert main(["--out", str(target)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert target.read_text() == "keep me"
