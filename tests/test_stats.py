"""The intervals (rliable's stratified bootstrap: IQM, mean, probability of improvement) on small
made-up runs with known answers, step-wise curves on a grid, and reading metrics tables."""

import math

import numpy as np
import pytest
from rliable import metrics

from benchmarks.study.intervals import (
    Estimate,
    band,
    improvement,
    interval,
    iqm,
    probability_of_improvement,
)
from benchmarks.study.stats import read_metrics, step_interpolate

# The IQM and probability of improvement against rliable's own ---------------------------------------


def test_iqm_of_known_sets_drops_a_quarter_at_each_end():
    assert interval([0, 1, 2, 3, 4, 5, 6, 7], resamples=100).value == 3.5
    assert interval([0.1, 0.5, 0.6, 0.7, 1.0], resamples=100).value == pytest.approx(0.6)
    assert interval([0.9, 0.0, 0.3], resamples=100).value == pytest.approx(0.4)
    assert interval([0.2, 0.2, 0.2, 0.2, 1.0], resamples=100).value == pytest.approx(0.2)


def test_iqm_and_probability_of_improvement_are_rlibles():
    rng = np.random.default_rng(1)
    for _ in range(200):
        x = rng.random((int(rng.integers(1, 9)), 1))
        y = rng.random((int(rng.integers(1, 9)), 1))
        if rng.random() < 0.5:
            x, y = np.round(x, 1), np.round(y, 1)
        assert iqm(x)[0] == pytest.approx(metrics.aggregate_iqm(x))
        assert probability_of_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y))


def test_a_condition_that_dominates_has_probability_of_improvement_1_with_its_ci_at_1():
    better, worse = [0.7, 0.8, 0.82, 0.78, 0.84], [0.1, 0.2, 0.15, 0.3, 0.12]
    assert improvement(better, worse, resamples=2000) == Estimate(1.0, 1.0, 1.0, 5)
    assert improvement(worse, better, resamples=2000) == Estimate(0.0, 0.0, 0.0, 5)


def test_identical_conditions_give_one_half():
    runs = [0.2, 0.5, 0.6, 0.9, 0.4]
    same = improvement(runs, runs, resamples=2000)
    assert same.value == 0.5 and same.low < 0.5 < same.high
    assert improvement([0.5] * 5, [0.5] * 5, resamples=500) == Estimate(0.5, 0.5, 0.5, 5)


def test_ties_count_half_and_the_reverse_reading_is_one_minus():
    assert improvement([0.5, 0.6], [0.5, 0.4], resamples=100).value == 0.875
    forward = improvement([0.3, 0.6, 0.7, 0.5], [0.4, 0.5, 0.2], resamples=1000)
    reverse = improvement([0.4, 0.5, 0.2], [0.3, 0.6, 0.7, 0.5], resamples=1000)
    assert forward.value + reverse.value == pytest.approx(1.0)
    assert forward.n == reverse.n == 3


def test_an_empty_side_gives_no_estimate():
    empty = improvement([0.5, 0.6], [math.nan], resamples=100)
    assert empty.n == 0 and math.isnan(empty.value)
    assert improvement([0.7], [0.2], resamples=100) == Estimate(1.0, 1.0, 1.0, 1)


# Intervals: seeded, sensible, NaN-tolerant ----------------------------------------------------------


def test_constant_data_gives_a_zero_width_interval_at_the_value():
    for statistic in ("iqm", "mean"):
        assert interval([0.5] * 6, statistic, resamples=100) == Estimate(0.5, 0.5, 0.5, 6)


def test_the_95_percent_interval_of_the_mean_covers_the_true_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(7)
    covered = 0
    for trial in range(300):
        sample = rng.normal(loc=0.4, scale=0.2, size=30)
        estimate = interval(sample, "mean", resamples=400, seed=trial)
        assert estimate.value == pytest.approx(sample.mean())
        covered += estimate.low <= 0.4 <= estimate.high
    assert 0.85 <= covered / 300 <= 0.99


def test_more_spread_gives_a_wider_interval():
    narrow = interval([0.45, 0.5, 0.55, 0.5, 0.5], "mean", resamples=2000)
    wide = interval([0.05, 0.5, 0.95, 0.5, 0.5], "mean", resamples=2000)
    assert wide.high - wide.low > 3 * (narrow.high - narrow.low)


def test_same_seed_same_interval_other_seed_other_interval_and_no_global_rng():
    values = [0.2, 0.3, 0.9, 0.1, 0.6]
    state = np.random.get_state()[1].copy()
    assert interval(values, seed=3, resamples=500) == interval(values, seed=3, resamples=500)
    assert interval(values, seed=3, resamples=500) != interval(values, seed=4, resamples=500)
    assert improvement(values, [0.5, 0.4], seed=3, resamples=500) == improvement(values, [0.5, 0.4], seed=3,
                                                                                  resamples=500)
    assert (np.random.get_state()[1] == state).all()


def test_nans_are_dropped_and_one_value_is_its_own_interval():
    assert interval([math.nan, 0.25, math.nan]) == Estimate(0.25, 0.25, 0.25, 1)
    assert interval([0.2, math.nan, 0.4], resamples=300) == interval([0.2, 0.4], resamples=300)
    empty = interval([math.nan])
    assert empty.n == 0 and math.isnan(empty.value) and math.isnan(empty.low)


def test_bad_confidence_and_resamples_are_refused():
    with pytest.raises(ValueError, match="confidence"):
        interval([1.0, 2.0], confidence=95)
    with pytest.raises(ValueError, match="resamples"):
        improvement([1.0], [2.0], resamples=0)


def test_overlap_of_intervals():
    a, b, c = Estimate(0.5, 0.4, 0.6, 5), Estimate(0.7, 0.6, 0.8, 5), Estimate(0.9, 0.85, 0.95, 5)
    assert a.overlaps(b) and b.overlaps(a)
    assert not a.overlaps(c) and not c.overlaps(a)
    assert not a.overlaps(Estimate(math.nan, math.nan, math.nan, 0))


def test_band_is_the_statistic_of_each_grid_column_with_its_interval():
    curves = np.array([[0.0, 0.2, 1.0, 0.3], [0.0, 0.4, 1.0, 0.6], [0.0, 0.9, math.nan, 0.9], [0.0, 0.5, 1.0, 0.1]])
    value, low, high = band(curves, "iqm", resamples=500, seed=5)
    assert value[:2] == pytest.approx([0.0, 0.45])
    assert (value[2], low[2], high[2]) == (1.0, 1.0, 1.0)
    assert (low[0], high[0]) == (0.0, 0.0)
    assert (low <= value).all() and (value <= high).all() and high[1] > low[1]
    mean, _, _ = band(curves, "mean", resamples=200)
    assert mean == pytest.approx([0.0, 0.5, 1.0, 0.475])


# Step-wise curves and metrics tables -----------------------------------------------------------------


def test_step_interpolation_holds_the_last_evaluation():
    x = [100, 250, 400]
    y = [0.1, 0.5, 0.3]
    grid = [0, 99, 100, 101, 249, 250, 399, 400, 1000]
    got = step_interpolate(x, y, grid)
    assert np.isnan(got[:2]).all()
    assert got[2:].tolist() == [0.1, 0.1, 0.1, 0.5, 0.5, 0.3, 0.3]


def test_step_interpolation_skips_unmeasured_points_and_sorts():
    got = step_interpolate([300, 100, 200], [0.9, 0.2, math.nan], [150, 250, 300])
    assert got.tolist() == [0.2, 0.2, 0.9]
    assert np.isnan(step_interpolate([], [], [1, 2])).all()


def test_read_metrics_parses_empty_cells_as_nan_and_ignores_a_torn_last_line(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text("episode,env_steps,success_rate\n10,600,0.25\n20,1200,\n30,18")
    columns = read_metrics(path)
    assert columns["episode"].tolist() == [10.0, 20.0]
    assert columns["env_steps"].tolist() == [600.0, 1200.0]
    assert columns["success_rate"][0] == 0.25 and math.isnan(columns["success_rate"][1])
