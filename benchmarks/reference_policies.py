"""Two hand-written students on a preset's held-out goals: what its success rates mean.

- ``straight``: half throttle, wheels straight: succeeds only on goals that lie ahead.
- ``pursuit``: throttle 0.6, steering proportional to the goal's bearing in the car's frame
  (clipped to the steering range); a forward-only car, so goals behind it need a wide turn.

Both run through :func:`amtc.experiment.builders.evaluate` on the preset's evaluation sets, exactly as a
trained student is evaluated. Run:
``python -m benchmarks.reference_policies [--config PRESET] [key=value ...]`` (the overrides of
``python -m amtc.train``, e.g. the ``eval.*`` keys a sweep's scale sets).
"""

from __future__ import annotations

import argparse

import torch
from tensordict import TensorDictBase

from amtc.envs.car import ACTION_HIGH
from amtc.experiment.builders import evaluate, make_eval_sets
from amtc.experiment.config import load_config
from amtc.learning.networks import car_frame_features

STEER_GAIN = 2.0
"""Steering angle (rad) per radian of goal bearing."""


class ReferencePolicy(torch.nn.Module):
    """Throttle ``throttle``; steer ``gain`` x the goal's bearing, clipped to the box."""

    def __init__(self, throttle: float, gain: float):
        super().__init__()
        self.throttle, self.gain = throttle, gain

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        features = car_frame_features(tensordict["state"])
        bearing = torch.atan2(features[..., -2], features[..., -3])
        limit = float(ACTION_HIGH[1])
        steer = (self.gain * bearing).clamp(-limit, limit)
        throttle = torch.full_like(steer, self.throttle)
        return tensordict.set("action", torch.stack([throttle, steer], dim=-1))


POLICIES = {"straight": ReferencePolicy(0.5, 0.0), "pursuit": ReferencePolicy(0.6, STEER_GAIN)}


def measure(preset: str | None = None, overrides: list[str] = ()) -> dict[str, dict[str, float]]:
    """Success rate of each reference policy on each of the preset's evaluation sets."""
    config = load_config(preset, overrides)
    eval_sets = make_eval_sets(config)
    results = {}
    for name, policy in POLICIES.items():
        for set_name, result in evaluate(policy, eval_sets, config, "cpu").items():
            results[f"{name}/{set_name}"] = {"success_rate": result.success_rate,
                                             "final_distance": result.final_distance}
    return results


def preset_arguments(description: str) -> argparse.Namespace:
    """``--config PRESET`` and ``key=value`` overrides, as ``python -m amtc.train`` takes them."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--config", default=None, help="a preset name or YAML file (default: default)")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    return parser.parse_args()


def main() -> None:
    args = preset_arguments(__doc__.splitlines()[0])
    print("| policy / held-out set | success rate | final distance (m) |\n|---|---|---|")
    for name, r in measure(args.config, args.overrides).items():
        print(f"| {name} | {r['success_rate']:.2f} | {r['final_distance']:.2f} |")


if __name__ == "__main__":
    main()
