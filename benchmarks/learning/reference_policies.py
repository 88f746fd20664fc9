"""Hand-written students on a preset's held-out goals: what its success rates mean.

- ``straight``: half throttle, wheels straight: succeeds only on goals that lie ahead.
- ``pursuit``: throttle 0.6, steering proportional to the goal's bearing in the car's frame
  (clipped to the steering range); a forward-only car, so goals behind it need a wide turn.
- ``turn-then-pursue``: while the goal lies more than 75 degrees off the heading, full lock
  towards it at throttle 0.4 (a tight turn); then pursuit at full throttle, steering 4 x the
  bearing. The best of the :data:`TURN_GRID` controllers on the default's held-out goals
  (``--grid`` prints them all), so it is tuned on the very goals it is scored on.

In PointMaze (``game.world: point_maze``, the ``maze`` preset) the ball has no heading, so:

- ``still``: no force: succeeds only on goals within the success radius (none of the held-out ones);
- ``pursuit``: a force straight at the goal, ``2 (goal - position) - 0.5 velocity`` clipped to the
  box: the straight-line controller, which the maze's walls stop short of every goal round a corner.

All run through :func:`amtc.experiment.builders.evaluate` on the preset's evaluation sets, exactly as a
trained student is evaluated. Run:
``python -m benchmarks.learning.reference_policies [--config PRESET] [--grid] [key=value ...]`` (the
overrides of ``python -m amtc.train``, e.g. the ``eval.*`` keys a sweep's scale sets).
"""

from __future__ import annotations

import argparse
import itertools
import math

import torch
from tensordict import TensorDictBase

from amtc.envs.car import ACTION_HIGH
from amtc.experiment.builders import evaluate, make_eval_sets
from amtc.learning.networks import car_frame_features
from amtc.runs.config import load_config

STEER_GAIN = 2.0
"""Steering angle (rad) per radian of goal bearing."""


class ReferencePolicy(torch.nn.Module):
    """Throttle ``throttle``; steer ``gain`` x the goal's bearing, clipped to the box. With
    ``turn_bearing`` (rad), while the goal lies farther off the heading than that: full lock towards
    it at throttle ``turn_throttle`` instead."""

    def __init__(self, throttle: float, gain: float, turn_bearing: float = math.inf, turn_throttle: float = 0.0):
        super().__init__()
        self.throttle, self.gain = throttle, gain
        self.turn_bearing, self.turn_throttle = turn_bearing, turn_throttle

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        features = car_frame_features(tensordict["state"])
        bearing = torch.atan2(features[..., -2], features[..., -3])
        limit = float(ACTION_HIGH[1])
        steer = (self.gain * bearing).clamp(-limit, limit)
        throttle = torch.full_like(steer, self.throttle)
        turning = bearing.abs() > self.turn_bearing
        steer = torch.where(turning, limit * torch.sign(bearing), steer)
        throttle = torch.where(turning, torch.full_like(throttle, self.turn_throttle), throttle)
        return tensordict.set("action", torch.stack([throttle, steer], dim=-1))


TURN_GRID = {"turn_bearing": (45, 60, 75, 90), "turn_throttle": (0.2, 0.3, 0.4, 0.5), "throttle": (0.8, 1.0)}
"""The turn-then-pursue controllers ``--grid`` scores (bearings in degrees); pursuit gain 4."""


def turn_then_pursue(turn_bearing: float, turn_throttle: float, throttle: float) -> ReferencePolicy:
    """A tight turn while the goal lies more than ``turn_bearing`` degrees off, then pursuit."""
    return ReferencePolicy(throttle, 4.0, math.radians(turn_bearing), turn_throttle)


POLICIES = {"straight": ReferencePolicy(0.5, 0.0), "pursuit": ReferencePolicy(0.6, STEER_GAIN),
            "turn-then-pursue": turn_then_pursue(75, 0.4, 1.0)}


class BallPursuit(torch.nn.Module):
    """For a body without a heading, state [x, y, vx, vy, gx, gy]: the force ``gain`` x the way to
    the goal minus ``damping`` x the velocity, clipped to [-1, 1]."""

    def __init__(self, gain: float, damping: float):
        super().__init__()
        self.gain, self.damping = gain, damping

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = tensordict["state"]
        force = self.gain * (state[..., 4:6] - state[..., 0:2]) - self.damping * state[..., 2:4]
        return tensordict.set("action", force.clamp(-1.0, 1.0))


MAZE_POLICIES = {"still": BallPursuit(0.0, 0.0), "pursuit": BallPursuit(2.0, 0.5)}


def measure(preset: str | None = None, overrides: list[str] = (),
            policies: dict[str, torch.nn.Module] = POLICIES) -> dict[str, dict[str, float]]:
    """Success rate of each reference policy on each of the preset's evaluation sets (the maze's
    policies for a PointMaze preset, when ``policies`` is left as it is)."""
    config = load_config(preset, overrides)
    if policies is POLICIES and config.game.world == "point_maze":
        policies = MAZE_POLICIES
    eval_sets = make_eval_sets(config)
    results = {}
    for name, policy in policies.items():
        for set_name, result in evaluate(policy, eval_sets, config, "cpu").items():
            results[f"{name}/{set_name}"] = {"success_rate": result.success_rate,
                                             "final_distance": result.final_distance}
    return results


def preset_arguments(description: str, flag: tuple[str, str] | None = None) -> argparse.Namespace:
    """``--config PRESET`` and ``key=value`` overrides, as ``python -m amtc.train`` takes them, and
    with ``flag`` (name, help) one more on/off option of the benchmark."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--config", default=None, help="a preset name or YAML file (default: default)")
    if flag is not None:
        parser.add_argument(f"--{flag[0]}", action="store_true", help=flag[1])
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    return parser.parse_args()


def main() -> None:
    args = preset_arguments(__doc__.splitlines()[0], ("grid", "score every turn-then-pursue controller of TURN_GRID"))
    policies = POLICIES
    if args.grid:
        policies = {f"turn-then-pursue {b} deg, {t}, {f}": turn_then_pursue(b, t, f)
                    for b, t, f in itertools.product(*TURN_GRID.values())}
    print("| policy / held-out set | success rate | final distance (m) |\n|---|---|---|")
    for name, r in measure(args.config, args.overrides, policies).items():
        print(f"| {name} | {r['success_rate']:.2f} | {r['final_distance']:.2f} |")


if __name__ == "__main__":
    main()
