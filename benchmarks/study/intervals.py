"""Confidence intervals over seeds with rliable: the IQM, the mean, probability of improvement.

Why rliable (Agarwal et al., "Deep RL at the edge of the statistical precipice", NeurIPS 2021):
a condition has 5 seeds, too few for a normal approximation, and success rates are bounded and
often bunched; the field's answer is the interquartile mean (robust to one odd seed, less noisy
than the median) with stratified-bootstrap percentile intervals, and probability of improvement
to compare two conditions. rliable's ``StratifiedBootstrap`` (on the ``arch`` package) does the
resampling and the percentile intervals here.

Two departures from calling rliable as it comes, both checked against it in tests/test_stats.py:

- its bootstraps draw their indices from numpy's global RNG (``np.random.choice``), so they are
  reproducible only by seeding global state; the subclasses below draw from the bootstrap's own
  generator (``seed=``), so every interval here is fixed by its ``seed`` argument alone;
- the statistics are numpy forms of ``rliable.metrics.aggregate_iqm`` (the 25% trimmed mean) and
  ``probability_of_improvement`` (the Mann-Whitney U over the number of pairs, ties counting half):
  the scipy functions rliable calls cost about 0.5 ms a call, and a summary computes a few hundred
  intervals of 10,000 resamples each.

The scores of one interval are one value per run (a run's final success, say); a band is the
interval at each point of a grid (runs x points), each point resampled on its own.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from rliable.library import StratifiedBootstrap, StratifiedIndependentBootstrap

RESAMPLES = 10_000
SEED = 0
CONFIDENCE = 0.95
TRIM = 0.25
"""The interquartile mean drops this share of the scores at each end."""


@dataclass(frozen=True)
class Estimate:
    """A point estimate (an IQM, a mean, a probability of improvement) with its confidence
    interval; ``n`` counts the runs used (for a comparison, the smaller side's)."""

    value: float
    low: float
    high: float
    n: int

    def overlaps(self, other: Estimate) -> bool:
        """Whether the two intervals share a point (an empty estimate overlaps nothing)."""
        if self.n == 0 or other.n == 0:
            return False
        return self.low <= other.high and other.low <= self.high


def iqm(scores: np.ndarray) -> np.ndarray:
    """The interquartile mean of each column (runs x columns): ``rliable.metrics.aggregate_iqm``
    of that column, the mean of what is left after dropping ``TRIM`` of the runs at each end."""
    ordered = np.sort(scores, axis=0)
    cut = int(TRIM * ordered.shape[0])
    return ordered[cut:ordered.shape[0] - cut].mean(axis=0)


def mean(scores: np.ndarray) -> np.ndarray:
    """The mean of each column (runs x columns)."""
    return scores.mean(axis=0)


STATISTICS: dict[str, Callable[[np.ndarray], np.ndarray]] = {"iqm": iqm, "mean": mean}


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) of a run of X against a run of Y (runs x tasks each), ties counting half,
    averaged over tasks: ``rliable.metrics.probability_of_improvement``."""
    difference = x[:, None, :] - y[None, :, :]
    return float(((difference > 0).mean(axis=(0, 1)) + 0.5 * (difference == 0).mean(axis=(0, 1))).mean())


class _SeededBootstrap(StratifiedBootstrap):
    """rliable's stratified bootstrap, its indices drawn from its own generator."""

    def update_indices(self):
        return (self.generator.choice(self._num_items, self._args_shape, replace=True), *self._strata_indices)


class _SeededIndependentBootstrap(StratifiedIndependentBootstrap):
    """rliable's stratified bootstrap of independent samples, its indices drawn from its own generator."""

    def _get_indices(self, num_runs, array_shape, strata_indices):
        return (self.generator.choice(num_runs, array_shape, replace=True), *strata_indices)


def _check(confidence: float, resamples: int) -> None:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples}")


def _finite(values) -> np.ndarray:
    data = np.asarray(values, dtype=float).ravel()
    return data[~np.isnan(data)]


def interval(values, statistic: str = "iqm", *, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
             seed: int = SEED) -> Estimate:
    """``statistic`` (``iqm`` or ``mean``) of one value per run, with its stratified-bootstrap
    percentile interval; NaNs are dropped. No values give NaNs and ``n == 0``; one value, a
    zero-width interval at it. The same ``seed`` gives the same interval."""
    _check(confidence, resamples)
    data = _finite(values)
    if data.size == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    function = STATISTICS[statistic]
    scores = data[:, None]
    value = float(function(scores)[0])
    if data.size == 1:
        return Estimate(value, value, value, 1)
    low, high = _SeededBootstrap(scores, seed=seed).conf_int(
        function, reps=resamples, size=confidence, method="percentile").ravel()
    return Estimate(value, float(low), float(high), int(data.size))


def band(curves, statistic: str = "iqm", *, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
         seed: int = SEED) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``statistic``, low and high at every point of ``curves`` (runs x points). Points that every
    run has share one bootstrap; a point some runs lack (NaN) gets its own ``interval`` of the
    runs that have it."""
    _check(confidence, resamples)
    curves = np.atleast_2d(np.asarray(curves, dtype=float))
    value, low, high = (np.full(curves.shape[1], math.nan) for _ in range(3))
    complete = ~np.isnan(curves).any(axis=0)
    if complete.any() and curves.shape[0] > 0:
        scores = curves[:, complete]
        function = STATISTICS[statistic]
        value[complete] = function(scores)
        if scores.shape[0] == 1:
            low[complete] = high[complete] = value[complete]
        else:
            low[complete], high[complete] = _SeededBootstrap(scores, seed=seed).conf_int(
                function, reps=resamples, size=confidence, method="percentile")
    for j in np.flatnonzero(~complete):
        estimate = interval(curves[:, j], statistic, confidence=confidence, resamples=resamples, seed=seed)
        value[j], low[j], high[j] = estimate.value, estimate.low, estimate.high
    return value, low, high


def improvement(x_values, y_values, *, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                seed: int = SEED) -> Estimate:
    """Probability of improvement of X over Y (one value per run each) with its percentile
    interval, the runs of each resampled independently; NaNs are dropped. Either side empty
    gives NaNs and ``n == 0``."""
    _check(confidence, resamples)
    x, y = _finite(x_values)[:, None], _finite(y_values)[:, None]
    n = min(x.shape[0], y.shape[0])
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    value = probability_of_improvement(x, y)
    if x.shape[0] == 1 and y.shape[0] == 1:
        return Estimate(value, value, value, 1)
    low, high = _SeededIndependentBootstrap(x, y, seed=seed).conf_int(
        probability_of_improvement, reps=resamples, size=confidence, method="percentile").ravel()
    return Estimate(value, float(low), float(high), n)
