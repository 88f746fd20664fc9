import pytest

from benchmarks.learning.reference_policies import measure


@pytest.mark.slow
def test_default_held_out_goals_are_reachable_by_pursuit_and_not_by_driving_straight():
    results = measure(None)
    assert results["pursuit/train"]["success_rate"] >= 0.6
    assert results["pursuit/racetrack"]["success_rate"] >= 0.5
    assert results["straight/train"]["success_rate"] <= 0.3
    assert results["pursuit/train"]["final_distance"] < results["straight/train"]["final_distance"]


def test_turn_then_pursue_turns_tightly_towards_a_goal_far_off_the_heading_then_pursues():
    import math

    import torch
    from tensordict import TensorDict

    from benchmarks.learning.reference_policies import POLICIES

    # The car at the origin heading +x (yaw 0), goals 3 m away at these bearings (degrees, left positive).
    degrees = torch.tensor([0.0, 30.0, -60.0, 80.0, -100.0, 170.0, -179.0])
    angles = torch.deg2rad(degrees)
    state = torch.zeros(len(degrees), 9)
    state[:, 7], state[:, 8] = 3.0 * torch.cos(angles), 3.0 * torch.sin(angles)
    action = POLICIES["turn-then-pursue"](TensorDict({"state": state}, [len(degrees)]))["action"]
    turning = degrees.abs() > 75
    turn = torch.stack([torch.full_like(angles, 0.4), 0.6 * torch.sign(angles)], 1)
    assert torch.allclose(action[turning], turn[turning])
    pursuing = torch.stack([torch.ones_like(angles), (4.0 * angles).clamp(-0.6, 0.6)], 1)
    assert torch.allclose(action[~turning], pursuing[~turning], atol=1e-6)
    assert action[0].tolist() == [1.0, 0.0] and math.isclose(action[1, 1].item(), 0.6, rel_tol=1e-6)
