import math
from dataclasses import replace

import pytest
import torch
from tensordict import TensorDict

from amtc.learning.networks import (
    LIGHT,
    MAP_SIZE,
    PAPER,
    ConvActor,
    ConvCritic,
    NetworkSpec,
    car_frame_features,
    goal_bearing_feature,
    make_action_spec,
    make_actor,
    make_critic,
    max_pool_map,
)

LOW = torch.tensor([0.0, -0.6])
HIGH = torch.tensor([1.0, 0.6])


def observation(batch_shape, state_dim, channels, generator, scale=1.0):
    state = scale * torch.randn(*batch_shape, state_dim, generator=generator)
    occupancy = (torch.rand(*batch_shape, channels, MAP_SIZE, MAP_SIZE, generator=generator) < 0.2).to(torch.uint8)
    return state, occupancy


@pytest.mark.parametrize("state_dim, channels", [(7, 2), (9, 3)])
def test_actor_and_critic_shapes_for_any_leading_batch_dims(state_dim, channels):
    generator = torch.Generator().manual_seed(0)
    actor = make_actor(state_dim=state_dim, map_channels=channels)
    critic = make_critic(state_dim=state_dim, map_channels=channels)
    for batch_shape in [(), (5,), (2, 3)]:
        state, occupancy = observation(batch_shape, state_dim, channels, generator)
        td = TensorDict({"state": state, "occupancy": occupancy}, batch_size=batch_shape)
        actor(td)
        assert td["action"].shape == (*batch_shape, 2)
        critic(td)
        assert td["state_action_value"].shape == (*batch_shape, 1)


def test_builders_use_the_documented_keys():
    actor = make_actor(state_dim=9, map_channels=3)
    critic = make_critic(state_dim=9, map_channels=3)
    assert actor.in_keys == ["state", "occupancy"] and actor.out_keys == ["action"]
    assert set(critic.in_keys) == {"state", "occupancy", "action"}
    assert critic.out_keys == ["state_action_value"]


def test_actor_stays_inside_the_box_for_extreme_inputs():
    generator = torch.Generator().manual_seed(1)
    actor = ConvActor(state_dim=9, map_channels=3, network=LIGHT, action_low=LOW, action_high=HIGH)
    for scale in (1.0, 1e3, 1e6):
        state, occupancy = observation((64,), 9, 3, generator, scale=scale)
        action = actor(state, occupancy)
        assert torch.isfinite(action).all()
        assert (action >= LOW).all() and (action <= HIGH).all()
    full_map = torch.ones(4, 3, MAP_SIZE, MAP_SIZE, dtype=torch.uint8)
    action = actor(torch.full((4, 9), -1e6), full_map)
    assert (action >= LOW).all() and (action <= HIGH).all()


def test_actor_reaches_both_ends_of_throttle_and_steer():
    generator = torch.Generator().manual_seed(2)
    actor = ConvActor(state_dim=7, map_channels=2, network=LIGHT, action_low=LOW, action_high=HIGH)
    state, occupancy = observation((8,), 7, 2, generator)
    last = actor.head[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(50.0)
        assert torch.allclose(actor(state, occupancy), HIGH.expand(8, 2))
        last.bias.fill_(-50.0)
        assert torch.allclose(actor(state, occupancy), LOW.expand(8, 2))
        last.bias.zero_()
        assert torch.allclose(actor(state, occupancy), ((LOW + HIGH) / 2).expand(8, 2))


def test_uint8_and_float_maps_give_the_same_outputs():
    generator = torch.Generator().manual_seed(3)
    actor = ConvActor(state_dim=9, map_channels=3, network=LIGHT, action_low=LOW, action_high=HIGH)
    critic = ConvCritic(state_dim=9, map_channels=3, network=LIGHT)
    state, occupancy = observation((6,), 9, 3, generator)
    action = actor(state, occupancy)
    assert torch.equal(action, actor(state, occupancy.float()))
    assert torch.equal(critic(state, occupancy, action), critic(state, occupancy.float(), action))


def test_critic_depends_on_the_action():
    generator = torch.Generator().manual_seed(4)
    critic = ConvCritic(state_dim=9, map_channels=3, network=LIGHT)
    state, occupancy = observation((6,), 9, 3, generator)
    q_low = critic(state, occupancy, LOW.expand(6, 2))
    q_high = critic(state, occupancy, HIGH.expand(6, 2))
    assert not torch.allclose(q_low, q_high)


def test_documented_feature_sizes_of_the_presets():
    paper = ConvCritic(state_dim=9, map_channels=3, network=PAPER)
    light = ConvCritic(state_dim=9, map_channels=3, network=LIGHT)
    assert PAPER.map_output_size() == 5 and paper.encoder.out_features == 64 * 5 * 5 + 64
    assert LIGHT.map_output_size() == 7 and light.encoder.out_features == 32 * 7 * 7 + 64
    assert [layer.out_features for layer in paper.head if isinstance(layer, torch.nn.Linear)] == [256, 256, 1]
    assert [layer.out_features for layer in light.head if isinstance(layer, torch.nn.Linear)] == [128, 128, 1]


def test_same_seed_builds_the_same_networks():
    torch.manual_seed(7)
    first = make_actor(state_dim=9, map_channels=3)
    torch.manual_seed(7)
    second = make_actor(state_dim=9, map_channels=3)
    third = make_actor(state_dim=9, map_channels=3)
    pairs = list(zip(first.parameters(), second.parameters()))
    assert all(torch.equal(a, b) for a, b in pairs)
    assert not all(torch.equal(a, c) for a, c in zip(first.parameters(), third.parameters()))


def test_action_spec_is_the_box():
    spec = make_action_spec()
    assert torch.equal(spec.space.low, LOW) and torch.equal(spec.space.high, HIGH)
    assert spec.shape == (2,) and spec.dtype == torch.float32


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(conv_channels=(16, 32), kernels=(8,), strides=(4, 2)),
        dict(conv_channels=(), kernels=(), strides=()),
        dict(conv_channels=(16, 0), kernels=(8, 4), strides=(4, 2)),
        dict(conv_channels=[16], kernels=(8,), strides=(4,)),
    ],
)
def test_bad_network_config_raises(kwargs):
    with pytest.raises(ValueError, match="NetworkSpec"):
        NetworkSpec(state_hidden=64, head=(128,), **kwargs)


def test_conv_stack_larger_than_the_map_raises():
    network = NetworkSpec(
        conv_channels=(8, 8, 8), kernels=(8, 8, 8), strides=(4, 4, 4), state_hidden=8, head=(8,)
    )
    with pytest.raises(ValueError, match="do not fit"):
        make_actor(state_dim=7, map_channels=2, network=network)


def test_car_frame_features_by_hand():
    # The car at (1, 2) facing +y (yaw pi/2) moving at (0, 3) m/s; the goal 4 m to its left.
    state = torch.tensor([1.0, 2.0, 0.0, 0.0, 0.5, 0.0, 3.0, -3.0, 2.0])
    features = car_frame_features(state)
    assert torch.equal(features[:9], state)
    expected = torch.tensor([3.0, 0.0, 0.0, 4.0 / 11.0, 4.0 / 11.0])
    assert torch.allclose(features[9:], expected, atol=1e-6)
    teacher = car_frame_features(state[:7].expand(3, 7))
    assert teacher.shape == (3, 9) and torch.allclose(teacher[:, 7:], torch.tensor([3.0, 0.0]), atol=1e-6)


def test_car_frame_features_turn_with_the_car():
    # Rotating the whole scene (car, velocity, goal) about the origin leaves the car-frame part alone.
    generator = torch.Generator().manual_seed(3)
    state, _ = observation((16,), 9, 3, generator)
    state[:, 4] = torch.rand(16, generator=generator) * 2 - 1
    turned = moved_scene(state, angle=0.7)
    assert torch.allclose(car_frame_features(turned)[:, 9:], car_frame_features(state)[:, 9:], atol=1e-5)


def moved_scene(state, angle, shift=(0.0, 0.0)):
    """Student states [N, 9] of the same scene (car, velocity, goal) rotated by ``angle`` about
    the origin, then shifted by ``shift`` (m)."""
    rot = torch.tensor([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved = state.clone()
    for columns in ((0, 1), (5, 6), (7, 8)):
        moved[:, list(columns)] = state[:, list(columns)] @ rot.T
    moved[:, [0, 1]] += torch.tensor(shift)
    moved[:, [7, 8]] += torch.tensor(shift)
    moved[:, 4] = torch.remainder(state[:, 4] + angle / math.pi + 1.0, 2.0) - 1.0
    return moved


def test_an_egocentric_student_acts_and_values_alike_wherever_the_scene_stands():
    network = replace(LIGHT, map_view="none", car_frame=True, goal_bearing=True, egocentric=True)
    torch.manual_seed(0)
    actor = ConvActor(state_dim=9, map_channels=3, network=network, action_low=LOW, action_high=HIGH)
    critic = ConvCritic(state_dim=9, map_channels=3, network=network)
    world_frame = ConvActor(state_dim=9, map_channels=3, network=replace(network, egocentric=False),
                            action_low=LOW, action_high=HIGH)
    assert actor.encoder.vector[0].in_features == 2 + 5 + 1
    generator = torch.Generator().manual_seed(7)
    state, occupancy = observation((32,), 9, 3, generator)
    state[:, 4] = torch.rand(32, generator=generator) * 2 - 1
    moved = moved_scene(state, angle=2.1, shift=(-4.0, 3.5))
    action = actor(state, occupancy)
    torch.testing.assert_close(actor(moved, occupancy), action, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(critic(moved, occupancy, action), critic(state, occupancy, action),
                               atol=1e-5, rtol=1e-5)
    assert not torch.allclose(world_frame(moved, occupancy), world_frame(state, occupancy), atol=1e-3)
    # Roll and pitch stay: they are the same at every pose, and the network still reads them.
    tilted = state.clone()
    tilted[:, 2] += 0.2
    assert not torch.allclose(actor(tilted, occupancy), action)
    # Teachers keep their whole state.
    teacher = ConvActor(state_dim=7, map_channels=2, network=network, action_low=LOW, action_high=HIGH)
    assert teacher.encoder.vector[0].in_features == 7 + 2
    with pytest.raises(ValueError, match="egocentric needs car_frame"):
        replace(LIGHT, egocentric=True)


def test_goal_bearing_by_hand():
    # The car at (1, 2) facing +y: a goal 4 m to its left is at +90 degrees, one straight behind
    # it at 180 (either sign), one ahead at 0, one to its right and a little behind at -135.
    car = torch.tensor([1.0, 2.0, 0.0, 0.0, 0.5, 0.0, 3.0])
    goals = torch.tensor([[-3.0, 2.0], [1.0, -1.0], [1.0, 7.0], [3.0, 0.0]])
    bearing = goal_bearing_feature(torch.cat([car.expand(4, 7), goals], dim=1))
    assert bearing.shape == (4, 1)
    assert torch.allclose(bearing[:, 0].abs(), torch.tensor([0.5, 1.0, 0.0, 0.75]), atol=1e-6)
    assert bearing[0, 0] > 0 and bearing[3, 0] < 0
    # With the car-frame features the bearing comes last, from the same car-frame goal.
    state = torch.cat([car.expand(4, 7), goals], dim=1)
    assert torch.equal(car_frame_features(state, goal_bearing=True),
                       torch.cat([car_frame_features(state), bearing], dim=1))


def test_goal_bearing_reaches_only_the_student():
    network = replace(LIGHT, map_view="none", car_frame=True, goal_bearing=True)
    student = ConvActor(state_dim=9, map_channels=3, network=network, action_low=LOW, action_high=HIGH)
    teacher = ConvActor(state_dim=7, map_channels=2, network=network, action_low=LOW, action_high=HIGH)
    assert student.encoder.vector[0].in_features == 9 + 5 + 1
    assert teacher.encoder.vector[0].in_features == 7 + 2
    generator = torch.Generator().manual_seed(6)
    state, occupancy = observation((5,), 9, 3, generator)
    action = student(state, occupancy)
    # The bearing is the last input of the state layer: without its weights the action changes.
    with torch.no_grad():
        student.encoder.vector[0].weight[:, -1] = 0.0
    assert not torch.allclose(student(state, occupancy), action)


def test_car_frame_and_map_pool_options_build_working_networks():
    network = replace(LIGHT, map_pool=3, kernels=(5, 3), strides=(2, 2), car_frame=True)
    assert network.map_output_size() == 5
    generator = torch.Generator().manual_seed(4)
    state, occupancy = observation((6,), 9, 3, generator)
    actor = ConvActor(state_dim=9, map_channels=3, network=network, action_low=LOW, action_high=HIGH)
    critic = ConvCritic(state_dim=9, map_channels=3, network=network)
    assert critic.encoder.out_features == 32 * 5 * 5 + 64
    action = actor(state, occupancy)
    assert action.shape == (6, 2) and critic(state, occupancy, action).shape == (6, 1)
    # The goal now reaches the actor through the car-frame features as well as the raw state.
    moved = state.clone()
    moved[:, 7] += 3.0
    assert not torch.allclose(actor(moved, occupancy), action)


def test_map_pool_keeps_every_occupied_pixel():
    generator = torch.Generator().manual_seed(5)
    maps = (torch.rand(4, 3, MAP_SIZE, MAP_SIZE, generator=generator) < 0.05).to(torch.uint8)
    pooled = max_pool_map(maps, 5)
    assert pooled.shape == (4, 3, 15, 15) and pooled.dtype == torch.uint8
    expected = torch.nn.functional.max_pool2d(maps.float(), 5).to(torch.uint8)
    assert torch.equal(pooled, expected)


@pytest.mark.parametrize("kwargs", [dict(map_pool=0), dict(car_frame=1), dict(goal_bearing=1)])
def test_bad_network_options_raise(kwargs):
    with pytest.raises(ValueError, match="NetworkSpec"):
        replace(LIGHT, **kwargs)


def test_map_pool_must_divide_the_map():
    with pytest.raises(ValueError, match="map_pool"):
        replace(LIGHT, map_pool=4, kernels=(3, 3), strides=(1, 1)).map_output_size()
