"""The plot command: figures and summary from hand-written metrics of 2 conditions x 3 seeds."""

import csv
import json

import numpy as np
import pytest

from amtc.runs.run_dir import metric_columns
from benchmarks.study.intervals import interval
from benchmarks.study.plot import FIGURES, by_condition, curve, find_runs, main, make_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SEPARATED = {"1-teacher": [0.78, 0.80, 0.82], "no-curriculum": [0.08, 0.10, 0.12]}
OVERLAPPING = {"1-teacher": [0.10, 0.50, 0.30], "no-curriculum": [0.20, 0.40, 0.25]}


def write_metrics(path, finals, seed):
    """Four evaluations whose env steps differ by seed; success rises linearly to ``final``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = metric_columns(1)
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=columns)
        writer.writeheader()
        for k in range(1, 5):
            writer.writerow({**{c: "" for c in columns}, "episode": 10 * k, "env_steps": 1000 * k + 37 * seed,
                             "wall_time": 60.0 * k, "success_rate": finals * k / 4,
                             "racetrack_success_rate": finals * k / 8, "student_reward_last100": 5 * finals * k / 4})


def make_sweep(folder, finals_by_condition):
    for preset, finals in finals_by_condition.items():
        for seed, final in enumerate(finals):
            write_metrics(folder / preset / f"seed{seed}" / "metrics.csv", final, seed)
    record = {"commands": ["python -m benchmarks.study.sweep --out X --env-steps 4000"], "base": None,
              "overrides": ["game.teacher_steps=20"], "env_steps": 4000, "conditions": list(finals_by_condition),
              "seeds": [0, 1, 2]}
    (folder / "sweep.json").write_text(json.dumps(record))
    return folder


def test_report_writes_the_pngs_and_a_summary_that_says_the_conditions_separated(tmp_path):
    sweep = make_sweep(tmp_path / "sweep", SEPARATED)
    out = tmp_path / "results"
    written = make_report(sweep, out, resamples=2000)
    for figure in FIGURES:
        data = (out / figure.file).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    assert out / "summary.md" in written
    summary = (out / "summary.md").read_text()
    one = interval(SEPARATED["1-teacher"], "mean", resamples=2000)
    row = next(line for line in summary.splitlines() if line.startswith("| 1-teacher |"))
    cells = [cell.strip() for cell in row.split("|")[1:-1]]
    assert cells[1] == "3 (0,1,2)"
    assert cells[2] == f"{one.value:.2f} [{one.low:.2f}, {one.high:.2f}]"
    assert cells[3].startswith("0.40 [")
    assert cells[4] == "4,037" and cells[5] == "40.0" and cells[6] == "4.0"
    assert "4,000 environment steps per run" in summary
    assert "python -m benchmarks.study.sweep --out X --env-steps 4000" in summary
    assert "At this budget the conditions separated:" in summary
    assert "did not separate" not in summary
    assert "Not yet at the budget" not in summary


def test_summary_says_plainly_when_the_intervals_overlap(tmp_path):
    sweep = make_sweep(tmp_path / "sweep", OVERLAPPING)
    make_report(sweep, resamples=2000)
    summary = (sweep / "summary.md").read_text()
    assert "At this budget the conditions did not separate" in summary
    assert "- 1-teacher 0.30 [" in summary and "the intervals overlap" in summary


def test_summary_names_runs_short_of_the_budget(tmp_path):
    sweep = make_sweep(tmp_path / "sweep", OVERLAPPING)
    record = json.loads((sweep / "sweep.json").read_text())
    (sweep / "sweep.json").write_text(json.dumps({**record, "env_steps": 4020}))
    make_report(sweep, resamples=200)
    summary = (sweep / "summary.md").read_text()
    assert "Not yet at the budget (an unfinished sweep): 1-teacher seed 0, no-curriculum seed 0." in summary


def test_collect_copies_the_csvs_and_the_report_can_be_rebuilt_from_them(tmp_path):
    sweep = make_sweep(tmp_path / "sweep", SEPARATED)
    out = tmp_path / "results"
    (out / "runs").mkdir(parents=True)
    (out / "runs" / "old-seed9.csv").write_text("stale")
    assert main([str(sweep), "--out", str(out), "--collect", "--resamples", "500"]) == 0
    names = sorted(p.name for p in (out / "runs").iterdir())
    assert names == [f"{c}-seed{s}.csv" for c in ("1-teacher", "no-curriculum") for s in range(3)]
    assert (out / "runs" / "1-teacher-seed2.csv").read_bytes() == \
        (sweep / "1-teacher" / "seed2" / "metrics.csv").read_bytes()
    assert json.loads((out / "sweep.json").read_text())["env_steps"] == 4000
    first = (out / "summary.md").read_text()
    assert main([str(out), "--resamples", "500"]) == 0
    assert (out / "summary.md").read_text() == first
    assert {r.preset for r in find_runs(out)} == {"1-teacher", "no-curriculum"}


def test_curve_holds_each_run_step_wise_on_a_grid_up_to_the_shortest_run(tmp_path):
    sweep = make_sweep(tmp_path / "sweep", SEPARATED)
    runs = by_condition(find_runs(sweep))["1-teacher"]
    grid, mean, low, high = curve(runs, "success_rate", points=5, resamples=200)
    assert grid.tolist() == [0.0, 1000.0, 2000.0, 3000.0, 4000.0]
    assert np.isnan(mean[0])
    assert mean[1] == pytest.approx(0.78 / 4)
    assert mean[2] == pytest.approx((0.78 * 2 + 0.80 + 0.82) / 4 / 3)
    assert mean[4] == pytest.approx((0.78 * 4 + 0.80 * 3 + 0.82 * 3) / 4 / 3)
    assert (low[1:] <= mean[1:]).all() and (mean[1:] <= high[1:]).all()


def test_no_runs_is_an_error(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    assert "no runs" in capsys.readouterr().err
