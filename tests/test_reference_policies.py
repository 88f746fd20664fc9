from benchmarks.reference_policies import measure


def test_default_held_out_goals_are_reachable_by_pursuit_and_not_by_driving_straight():
    results = measure(None)
    assert results["pursuit/train"]["success_rate"] >= 0.6
    assert results["pursuit/racetrack"]["success_rate"] >= 0.5
    assert results["straight/train"]["success_rate"] <= 0.3
    assert results["pursuit/train"]["final_distance"] < results["straight/train"]["final_distance"]
