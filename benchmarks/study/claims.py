"""The study's claims and the rule that answers each, fixed in code before any run of the study.

Why fixed before the data: with 9 conditions, 5 seeds and several measures, a rule chosen after
seeing the numbers could be bent to any answer. Each claim is a set of comparisons "X over Y" on
one measure; each comparison is read off the probability of improvement P(X > Y) and its 95%
interval (``benchmarks.study.intervals.improvement``):

- a comparison that expects X better (``ABOVE``) *holds* when the interval lies wholly above 0.5,
  *fails* when it lies wholly below, and is *open* otherwise;
- one that expects X no better (``NOT_ABOVE``) *fails* when the interval lies wholly above 0.5
  and *holds* otherwise;
- a claim is *not yet decidable* while a condition it compares has fewer than the study's seeds;
  else *refuted* when any comparison fails, *supported* when all hold, *inconclusive* otherwise.

Success measures are decided on the fresh test set (``test``: goals drawn like the held-out ones,
``test_racetrack``); the held-out figures are reported beside them and decide nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from benchmarks.study.intervals import Estimate

ABOVE = "above"
NOT_ABOVE = "not above"

HOLDS, FAILS, OPEN, NO_DATA = "holds", "fails", "open", "too few seeds"
SUPPORTED, REFUTED, INCONCLUSIVE, UNDECIDABLE = "supported", "refuted", "inconclusive", "not yet decidable"

SUCCESS_MEASURES = ("test", "test_racetrack", "held_out", "racetrack")
"""Final success rates (``Columns`` roles); the first two decide, the others are reported beside."""
BESIDE = {"test": "held_out", "test_racetrack": "racetrack"}
"""The held-out measure reported beside each deciding one."""
REWARD = "reward"
"""The student's adversarial reward, averaged over all of a run's evaluations (Figure 4's curve)."""


@dataclass(frozen=True)
class Comparison:
    """P(``better`` > ``worse``) on ``measure``, and what the claim expects of it."""

    better: str
    worse: str
    measure: str
    expect: str = ABOVE

    def outcome(self, estimate: Estimate, enough: bool) -> str:
        """``holds``, ``fails`` or ``open`` by the rule above; ``NO_DATA`` when not ``enough``."""
        if not enough or estimate.n == 0:
            return NO_DATA
        if self.expect == ABOVE:
            return HOLDS if estimate.low > 0.5 else FAILS if estimate.high < 0.5 else OPEN
        return FAILS if estimate.low > 0.5 else HOLDS

    def describe(self) -> str:
        relation = ">" if self.expect == ABOVE else "no better than"
        return f"{self.better} {relation} {self.worse} ({self.measure})"


@dataclass(frozen=True)
class Claim:
    """A claim of the paper (C1-C4) or a question beyond it (Q1-Q3), and its comparisons."""

    key: str
    statement: str
    comparisons: tuple[Comparison, ...]

    @property
    def conditions(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(name for c in self.comparisons for name in (c.better, c.worse)))

    @property
    def measures(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(c.measure for c in self.comparisons))


def verdict(outcomes: Sequence[str]) -> str:
    """A claim's answer from its comparisons' outcomes, by the rule above."""
    if not outcomes or NO_DATA in outcomes:
        return UNDECIDABLE
    if FAILS in outcomes:
        return REFUTED
    if all(outcome == HOLDS for outcome in outcomes):
        return SUPPORTED
    return INCONCLUSIVE


CLAIMS: tuple[Claim, ...] = (
    Claim("C1", "A teacher curriculum beats no curriculum: 1x4 beats the student alone on random goals, with "
                "relabelling (no-curriculum) and without (no-curriculum-no-her), and on random goals within reach, "
                "2-5 m away as the held-out goals (no-curriculum-near); supported only when it beats all three.",
          (Comparison("1x4", "no-curriculum", "test"), Comparison("1x4", "no-curriculum-no-her", "test"),
           Comparison("1x4", "no-curriculum-near", "test"))),
    Claim("C2", "More teachers generalise better: 4x1 > 2x2 > 1x4, on the test goals and the test racetrack.",
          (Comparison("4x1", "2x2", "test"), Comparison("2x2", "1x4", "test"),
           Comparison("4x1", "2x2", "test_racetrack"), Comparison("2x2", "1x4", "test_racetrack"))),
    Claim("C3", "Without BC the student learns little: 1x4 beats no-bc, and no-bc does no better than the "
                "student alone (no-curriculum).",
          (Comparison("1x4", "no-bc", "test"), Comparison("no-bc", "no-curriculum", "test", NOT_ABOVE))),
    Claim("C4", "More teachers give the student a harder adversarial game: its reward is lower with 2x2 "
                "than with 1x4, and lower with 4x1 than with 2x2.",
          (Comparison("1x4", "2x2", REWARD), Comparison("2x2", "4x1", REWARD))),
    Claim("Q1", "Learned teachers beat random ones: 1x4 beats random-teacher.",
          (Comparison("1x4", "random-teacher", "test"),)),
    Claim("Q2", "The teachers add to relabelling: 1x4 beats the student alone with the same relabelling, on "
                "random goals (no-curriculum) and on random goals within reach (no-curriculum-near); supported "
                "only when it beats both. Refuted means relabelling alone does better: it replaces the teachers.",
          (Comparison("1x4", "no-curriculum", "test"), Comparison("1x4", "no-curriculum-near", "test"))),
    Claim("Q3", "Relabelling adds to the paper's method: 1x4 beats no-her (the method as written).",
          (Comparison("1x4", "no-her", "test"),)),
)
"""The study's claims C1-C4 (the paper's) and its three questions beyond the paper."""


def claims_for(conditions: Sequence[str]) -> list[Claim]:
    """The claims a study of ``conditions`` answers, each on the comparisons whose two conditions it
    ran (a claim with none left is dropped, one with some left says so in its statement). Part B, in
    the random layout, runs five conditions: its C1 compares 1x4 with no-curriculum alone."""
    ran, kept = set(conditions), []
    for claim in CLAIMS:
        comparisons = tuple(c for c in claim.comparisons if {c.better, c.worse} <= ran)
        if comparisons == claim.comparisons:
            kept.append(claim)
        elif comparisons:
            left_out = ", ".join(sorted({name for c in claim.comparisons for name in (c.better, c.worse)} - ran))
            kept.append(replace(claim, comparisons=comparisons,
                                statement=f"{claim.statement} Here without {left_out}, which this study did not run: "
                                          f"{len(comparisons)} of its {len(claim.comparisons)} comparisons."))
    return kept


REQUIRED_PAIRS: tuple[tuple[str, str], ...] = (
    ("4x1", "1x4"), ("2x2", "1x4"), ("1x4", "no-bc"), ("1x4", "random-teacher"), ("1x4", "no-her"),
)
"""Comparisons the study reports beside every condition's over ``no-curriculum``."""
BASELINE = "no-curriculum"


def success_pairs(conditions: Sequence[str]) -> list[tuple[str, str]]:
    """Every pair whose probability of improvement the summary reports on success: each
    condition over the baseline, the required ones, and those of the claims."""
    pairs = [(name, BASELINE) for name in conditions if name != BASELINE]
    pairs += list(REQUIRED_PAIRS)
    pairs += [(c.better, c.worse) for claim in CLAIMS for c in claim.comparisons if c.measure != REWARD]
    return [pair for pair in dict.fromkeys(pairs) if set(pair) <= set(conditions)]


def reward_pairs(conditions: Sequence[str]) -> list[tuple[str, str]]:
    """The pairs compared on the student's reward (C4)."""
    pairs = [(c.better, c.worse) for claim in CLAIMS for c in claim.comparisons if c.measure == REWARD]
    return [pair for pair in dict.fromkeys(pairs) if set(pair) <= set(conditions)]
