"""The rule that answers the claims: each outcome of a comparison, each verdict, and the claims
themselves (they compare only the study's conditions, on the test set or the reward)."""

import math

import pytest

from benchmarks.study.claims import (
    ABOVE,
    CLAIMS,
    FAILS,
    HOLDS,
    INCONCLUSIVE,
    NO_DATA,
    NOT_ABOVE,
    OPEN,
    REFUTED,
    REQUIRED_PAIRS,
    REWARD,
    SUPPORTED,
    UNDECIDABLE,
    Comparison,
    claims_for,
    reward_pairs,
    success_pairs,
    verdict,
)
from benchmarks.study.conditions import STUDY_CONDITIONS
from benchmarks.study.evidence import ENV_STEPS, EPISODES, deciding_axis
from benchmarks.study.intervals import Estimate

NAMES = [condition.name for condition in STUDY_CONDITIONS]


@pytest.mark.parametrize("low, high, expect, outcome", [
    (0.6, 1.0, ABOVE, HOLDS), (0.5, 1.0, ABOVE, OPEN), (0.2, 0.8, ABOVE, OPEN), (0.0, 0.4, ABOVE, FAILS),
    (0.0, 0.5, ABOVE, OPEN), (0.6, 1.0, NOT_ABOVE, FAILS), (0.2, 0.8, NOT_ABOVE, HOLDS), (0.0, 0.3, NOT_ABOVE, HOLDS),
])
def test_a_comparison_holds_fails_or_stays_open_by_where_its_interval_lies(low, high, expect, outcome):
    comparison = Comparison("a", "b", "test", expect)
    assert comparison.outcome(Estimate((low + high) / 2, low, high, 5), enough=True) == outcome
    assert comparison.outcome(Estimate((low + high) / 2, low, high, 5), enough=False) == NO_DATA
    assert comparison.outcome(Estimate(math.nan, math.nan, math.nan, 0), enough=True) == NO_DATA


@pytest.mark.parametrize("outcomes, answer", [
    ([HOLDS, HOLDS], SUPPORTED), ([HOLDS], SUPPORTED), ([HOLDS, OPEN], INCONCLUSIVE), ([OPEN], INCONCLUSIVE),
    ([HOLDS, FAILS], REFUTED), ([OPEN, FAILS], REFUTED), ([FAILS], REFUTED),
    ([HOLDS, NO_DATA], UNDECIDABLE), ([FAILS, NO_DATA], UNDECIDABLE), ([], UNDECIDABLE),
])
def test_a_claim_is_supported_when_all_hold_refuted_when_one_fails_and_waits_for_its_seeds(outcomes, answer):
    assert verdict(outcomes) == answer


def test_the_claims_compare_the_studys_conditions_on_the_test_set_or_the_reward():
    assert [claim.key for claim in CLAIMS] == ["C1", "C2", "C3", "C4", "Q1", "Q2", "Q3"]
    for claim in CLAIMS:
        assert set(claim.conditions) <= set(NAMES), claim.key
        assert set(claim.measures) <= {"test", "test_racetrack", REWARD}, claim.key
    c2 = next(claim for claim in CLAIMS if claim.key == "C2")
    assert {(c.better, c.worse) for c in c2.comparisons} == {("4x1", "2x2"), ("2x2", "1x4")}
    assert c2.measures == ("test", "test_racetrack")
    worse = {claim.key: [c.worse for c in claim.comparisons] for claim in CLAIMS}
    assert worse["C1"] == ["no-curriculum", "no-curriculum-no-her", "no-curriculum-near"]
    assert worse["Q2"] == ["no-curriculum", "no-curriculum-near"]
    c4 = next(claim for claim in CLAIMS if claim.key == "C4")
    assert c4.measures == (REWARD,)
    assert [(c.better, c.worse) for c in c4.comparisons] == [("1x4", "2x2"), ("2x2", "4x1")]


def test_the_reported_pairs_hold_every_condition_over_no_curriculum_and_the_required_ones():
    pairs = success_pairs(NAMES)
    assert [(name, "no-curriculum") for name in NAMES if name != "no-curriculum"] == pairs[:8]
    assert set(REQUIRED_PAIRS) <= set(pairs) and ("4x1", "2x2") in pairs and len(pairs) == len(set(pairs))
    assert reward_pairs(NAMES) == [("1x4", "2x2"), ("2x2", "4x1")]
    assert success_pairs(["1x4", "no-bc"]) == [("1x4", "no-bc")]


def test_comparisons_with_a_condition_without_teachers_are_made_at_equal_env_steps():
    teachers = {"1x4": True, "4x1": True, "no-curriculum": False}
    assert deciding_axis("4x1", "1x4", teachers) == EPISODES
    assert deciding_axis("1x4", "no-curriculum", teachers) == ENV_STEPS
    assert deciding_axis("no-curriculum", "1x4", teachers) == ENV_STEPS


def test_a_study_of_fewer_conditions_answers_each_claim_on_the_comparisons_it_ran_and_says_so():
    everything = [c.name for c in STUDY_CONDITIONS]
    assert claims_for(everything) == list(CLAIMS)
    part_b = claims_for(["1x4", "2x2", "4x1", "no-bc", "no-curriculum"])
    assert [claim.key for claim in part_b] == ["C1", "C2", "C3", "C4", "Q2"]
    c1 = part_b[0]
    assert [(c.better, c.worse) for c in c1.comparisons] == [("1x4", "no-curriculum")]
    assert c1.statement.endswith("Here without no-curriculum-near, no-curriculum-no-her, which this study did not "
                                 "run: 1 of its 3 comparisons.")
    assert part_b[1] is CLAIMS[1] and part_b[2] is CLAIMS[2]
