import pytest

from benchmarks.learning.goal_spread import SETTINGS, spread


@pytest.mark.slow
def test_correlated_exploration_spreads_the_teachers_goals_wider_than_iid_noise():
    paper = SETTINGS["i.i.d. Gaussian, std 0.1 (paper)"]
    default = SETTINGS["Ornstein-Uhlenbeck, rho 0.9, std 0.5 (default)"]
    iid = spread(paper, trials=25, steps=60, num_envs=25)
    ou = spread(default, trials=25, steps=60, num_envs=25)
    assert ou["bearing_p90"] > 1.5 * iid["bearing_p90"] and ou["beyond_45"] > iid["beyond_45"]
    assert 1.0 < iid["distance"] < 4.0 and 1.0 < ou["distance"] < 4.0


def test_same_seed_same_spread():
    noise = SETTINGS[next(iter(SETTINGS))]
    assert spread(noise, trials=5, steps=10, num_envs=5) == spread(noise, trials=5, steps=10, num_envs=5)
