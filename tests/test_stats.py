"""Bootstrap CIs over seeds, step-wise curves on a grid, and reading metrics tables."""

import math

import numpy as np
import pytest

from benchmarks.stats import Estimate, bootstrap_band, bootstrap_ci, read_metrics, step_interpolate


def test_constant_data_gives_a_zero_width_interval_at_the_value():
    estimate = bootstrap_ci([0.5] * 6)
    assert (estimate.mean, estimate.low, estimate.high, estimate.n) == (0.5, 0.5, 0.5, 6)


def test_the_95_percent_interval_covers_the_true_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(7)
    covered = 0
    for trial in range(300):
        sample = rng.normal(loc=0.4, scale=0.2, size=30)
        estimate = bootstrap_ci(sample, resamples=2000, seed=trial)
        assert estimate.mean == pytest.approx(sample.mean())
        covered += estimate.low <= 0.4 <= estimate.high
    assert 0.89 <= covered / 300 <= 0.98


def test_interval_matches_the_normal_approximation_for_many_values():
    data = np.random.default_rng(1).normal(size=400)
    estimate = bootstrap_ci(data)
    half_width = 1.96 * data.std(ddof=0) / math.sqrt(data.size)
    assert estimate.high - estimate.low == pytest.approx(2 * half_width, rel=0.1)


def test_more_spread_gives_a_wider_interval():
    narrow = bootstrap_ci([0.45, 0.5, 0.55, 0.5, 0.5])
    wide = bootstrap_ci([0.05, 0.5, 0.95, 0.5, 0.5])
    assert wide.high - wide.low > 3 * (narrow.high - narrow.low)


def test_same_seed_same_interval_other_seed_other_interval():
    values = [0.2, 0.3, 0.9, 0.1, 0.6]
    assert bootstrap_ci(values, seed=3) == bootstrap_ci(values, seed=3)
    assert bootstrap_ci(values, seed=3) != bootstrap_ci(values, seed=4)


def test_nans_are_dropped_and_one_value_is_its_own_interval():
    assert bootstrap_ci([math.nan, 0.25, math.nan]) == Estimate(0.25, 0.25, 0.25, 1)
    assert bootstrap_ci([0.2, math.nan, 0.4], seed=0) == bootstrap_ci([0.2, 0.4], seed=0)
    empty = bootstrap_ci([math.nan])
    assert empty.n == 0 and math.isnan(empty.mean) and math.isnan(empty.low)


def test_bad_confidence_is_refused():
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci([1.0, 2.0], confidence=95)


def test_overlap_of_intervals():
    a, b, c = Estimate(0.5, 0.4, 0.6, 5), Estimate(0.7, 0.6, 0.8, 5), Estimate(0.9, 0.85, 0.95, 5)
    assert a.overlaps(b) and b.overlaps(a)
    assert not a.overlaps(c) and not c.overlaps(a)
    assert not a.overlaps(Estimate(math.nan, math.nan, math.nan, 0))


def test_band_is_the_interval_of_each_grid_column():
    curves = np.array([[0.0, 0.2, 1.0], [0.0, 0.4, 1.0], [0.0, 0.9, math.nan]])
    mean, low, high = bootstrap_band(curves, seed=5)
    assert mean == pytest.approx([0.0, 0.5, 1.0])
    middle = bootstrap_ci([0.2, 0.4, 0.9], seed=5)
    assert (low[1], high[1]) == (middle.low, middle.high)
    assert (low[0], high[0], low[2], high[2]) == (0.0, 0.0, 1.0, 1.0)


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
