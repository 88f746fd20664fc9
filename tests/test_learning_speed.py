"""benchmarks.learning.learning_speed: the medians, thresholds and the ratio against the strongest peer,
and a short real run of the harness that resumes without rerunning."""

import csv
import json

import pytest
from PIL import Image

from benchmarks.learning.learning_speed import (
    AMTC,
    Point,
    first_reaching,
    late_means,
    main,
    markdown,
    median_curve,
    read_curve,
    summarise,
    tenths,
)

pytestmark = pytest.mark.slow  # subprocesses and whole runs: not in the quick lane (-m "not slow")


def curve(*points):
    """Points from (wall_time, env_steps, test success) triples; the held-out success is the test's."""
    return [Point(float(t), int(steps), float(success), float(success), None) for t, steps, success in points]


def test_first_reaching_takes_the_first_evaluation_at_or_above_the_threshold():
    points = curve((60, 1000, 0.1), (120, 2000, 0.5), (180, 3000, 0.3), (240, 4000, 0.79),
                   (300, 5000, 0.8), (360, 6000, 0.9))
    assert first_reaching(points, 0.5) == points[1]  # equal counts; the later dip does not undo it
    assert first_reaching(points, 0.8) == points[4]  # 0.79 is not 0.8
    assert first_reaching(points, 0.95) is None
    assert first_reaching([], 0.5) is None


def test_medians_over_seeds_count_a_seed_that_never_reached_as_later_than_any():
    curves = {AMTC: {0: curve((100, 10, 0.5), (200, 20, 0.9)), 1: curve((300, 30, 0.5), (400, 40, 0.7)),
                     2: curve((50, 5, 0.2), (600, 60, 0.4))}}
    part = summarise(curves)["learners"][AMTC]
    assert part["median"]["test"] == 0.7
    assert part["median"]["reached"]["0.5"] == {"wall_time": 300.0, "env_steps": 30.0}  # 100, 300, never
    assert part["median"]["reached"]["0.8"] == {"wall_time": None, "env_steps": None}  # 200, never, never
    assert summarise(curves)["strongest_peer"] is None and summarise(curves)["ratio"] is None


def test_the_ratio_is_taken_against_the_peer_with_the_best_median_final_test_success():
    amtc = {0: curve((60, 9000, 0.4), (240, 30000, 0.7)), 1: curve((60, 9000, 0.65), (300, 40000, 0.8))}
    weak = {0: curve((600, 30000, 0.3)), 1: curve((600, 30000, 0.2))}
    strong = {0: curve((400, 20000, 0.7), (720, 40000, 0.6)), 1: curve((720, 40000, 0.7))}
    summary = summarise({AMTC: amtc, "td3-zoo": weak, "sac-zoo": strong})
    assert summary["strongest_peer"] == "sac-zoo"
    seeds = summary["ratio"]["seeds"]
    assert seeds[0] == {"rival_final_test": 0.6, "rival_wall_time": 720.0, "amtc_wall_time": 240.0,
                        "ratio": pytest.approx(1 / 3)}
    assert seeds[1]["ratio"] == pytest.approx(300 / 720)
    assert summary["ratio"]["median"] == pytest.approx((1 / 3 + 300 / 720) / 2)
    never = summarise({AMTC: {0: curve((60, 9000, 0.1))}, "td3-zoo": {0: curve((600, 30000, 0.5))}})
    assert never["ratio"]["seeds"][0]["ratio"] is None and never["ratio"]["median"] is None


def test_late_figures_average_the_evaluations_in_the_last_tenth_of_the_run():
    points = curve((100, 10, 0.2), (880, 88, 0.9), (900, 90, 0.6), (950, 95, 0.8), (1000, 100, 0.7))
    late = late_means(points)
    assert late["evaluations"] == 3 and late["from_wall_time"] == 900.0  # 880 is before 0.9 * 1000
    assert late["test"] == pytest.approx(0.7) and late["held_out"] == pytest.approx(0.7)
    assert late["test_racetrack"] is None and late["held_out_racetrack"] is None  # none in these points
    assert late_means(points[:1])["evaluations"] == 1  # the last evaluation always counts
    two = summarise({AMTC: {0: points, 1: curve((100, 10, 0.1), (1000, 100, 0.5))}})["learners"][AMTC]
    assert two["median"]["late"]["test"] == pytest.approx((0.7 + 0.5) / 2)


def test_each_tenth_of_the_run_averages_its_own_evaluations():
    points = curve((5, 1, 0.0), (10, 2, 0.2), (35, 3, 0.4), (39, 4, 0.6), (100, 5, 1.0))
    spans = tenths(points)
    assert len(spans) == 10
    assert spans[:4] == [0.0, pytest.approx(0.2), None, pytest.approx(0.5)]  # 10 s opens the second tenth
    assert spans[9] == late_means(points)["test"] == 1.0  # the run's end counts in its last tenth
    other = curve((5, 1, 0.4), (15, 2, 0.4), (35, 3, 0.0), (100, 5, 0.0))
    medians = summarise({AMTC: {0: points, 1: other}})["learners"][AMTC]["median"]["tenths"]
    assert medians[:4] == [pytest.approx(0.2), pytest.approx(0.3), None, pytest.approx(0.25)]


def test_the_median_curve_holds_each_seeds_latest_evaluation_where_every_seed_has_one():
    grid, middle = median_curve([curve((10, 1, 0.0), (30, 3, 1.0)), curve((20, 2, 0.5), (40, 4, 0.5)),
                                 curve((20, 2, 0.2), (50, 5, 0.9))], "wall_time", points=3)
    assert list(grid) == [20.0, 25.0, 30.0]
    assert list(middle) == [0.2, 0.2, 0.5]
    grid, _ = median_curve([curve((10, 10, 0.1), (20, 1000, 0.5))], "env_steps", points=3, log=True)
    assert list(grid) == pytest.approx([10.0, 100.0, 1000.0])


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _table(text, heading):
    """The body rows of the first table after ``heading``, as lists of cells."""
    lines = text[text.index(heading):].splitlines()
    rows = [line for line in lines if line.startswith("| ")]
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[1:]]


def test_a_short_run_writes_the_table_figure_and_raw_data_agrees_and_resumes(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out, work = tmp_path / "results", tmp_path / "work"
    arguments = ["--minutes", "0.2", "--seeds", "3", "--peers", "td3-net64", "--out", str(out), "--work", str(work),
                 "--amtc-config", "smoke", "--sb3-eval-every-steps", "100", "--sb3-eval-every-seconds", "4",
                 "episodes=100000"]
    assert main(arguments) == 0
    raw = out / "raw"
    assert all((out / name).is_file() for name in ("learning_speed.md", "learning_speed.png", "learning_speed.json"))
    assert all((raw / name).is_file() for name in ("amtc_seed3.csv", "amtc_seed3_config.yaml", "amtc_seed3.json",
                                                   "td3-net64_seed3.csv", "td3-net64_seed3.json"))
    assert Image.open(out / "learning_speed.png").size[0] > 500
    amtc, sb3 = _rows(raw / "amtc_seed3.csv"), _rows(raw / "td3-net64_seed3.csv")
    assert amtc and sb3 and "test_success_rate" in sb3[0]
    assert "seed: 3" in (raw / "amtc_seed3_config.yaml").read_text()

    text = (out / "learning_speed.md").read_text()
    every = _table(text, "## Every evaluation")
    expected = [["amtc", "3", f"{float(r['wall_time']):.1f}", f"{r['env_steps']} ({r['student_env_steps']})",
                 f"{float(r['test_success_rate']):.2f}", f"{float(r['success_rate']):.2f}",
                 f"{float(r['test_racetrack_success_rate']):.2f}", f"{float(r['racetrack_success_rate']):.2f}"]
                for r in amtc]
    expected += [["SB3 TD3 + HER (td3-net64)", "3", f"{float(r['wall_time']):.1f}", r["env_steps"],
                  f"{float(r['test_success_rate']):.2f}", f"{float(r['success_rate']):.2f}",
                  f"{float(r['test_racetrack_success_rate']):.2f}", f"{float(r['racetrack_success_rate']):.2f}"]
                 for r in sb3]
    assert every == expected
    finals = _table(text, "| learner | seeds | test success")
    for cells, rows in zip(finals, (amtc, sb3)):
        assert cells[1] == "3" and cells[2].startswith(f"{float(rows[-1]['test_success_rate']):.2f}")
    late = _table(text, "## Late figures")
    for cells, name in zip(late, ("amtc_seed3.csv", "td3-net64_seed3.csv")):
        mean = late_means(read_curve(raw / name))
        assert cells[1] == str(mean["evaluations"]) and cells[2].startswith(f"{mean['test']:.2f}")

    figures = json.loads((out / "learning_speed.json").read_text())
    curves = {AMTC: {3: read_curve(raw / "amtc_seed3.csv")}, "td3-net64": {3: read_curve(raw / "td3-net64_seed3.csv")}}
    assert figures["summary"] == json.loads(json.dumps(summarise(curves)))
    assert figures["summary"]["strongest_peer"] == "td3-net64"

    before = (raw / "amtc_seed3.csv").read_text()
    capsys.readouterr()
    assert main(arguments) == 0
    assert "0 of 2 learners to run" in capsys.readouterr().err
    assert (raw / "amtc_seed3.csv").read_text() == before
    assert markdown(curves, figures["summary"], figures["record"]) == (out / "learning_speed.md").read_text()


@pytest.mark.parametrize("arguments, message", [(["--minutes", "0"], "--minutes must be positive"),
                                                (["--amtc-config", "no-such-preset"], "no-such-preset"),
                                                (["--seeds", "1", "1"], "--seeds must be distinct"),
                                                (["--peers", "td3-best"], "unknown peer 'td3-best'")])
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
