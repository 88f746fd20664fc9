"""How many held-out goals a forward-only car can reach in time: the most any student can score.

The car cannot reverse, so a goal behind it needs a turn first, and some goals 2-5 m behind lie
out of reach in 90 steps (3 s). For every case of a preset's evaluation sets this tries a family
of hand-made manoeuvres and calls the goal reachable if any of them reaches it:

- full lock to one side (either) at throttle ``a`` for ``k`` steps, then
- pursuit: steering 4 x the goal's bearing (clipped to the lock) at throttle ``f``.

``k = 0`` is plain pursuit. A cleverer manoeuvre may reach more, so the share is a lower bound on
the reachable share: a student that scores above it has found a better manoeuvre, one that
scores far below it has room to learn. Each attempt runs in
:class:`amtc.envs.goal_reaching.GoalReachingEnv` reset to the case, as evaluation runs it.
``--behind`` also lists, for each held-out goal behind the car, how many of the family's turning
manoeuvres reach it and in how few steps: how much room the 90 steps leave.

    python -m benchmarks.learning.reachable_goals [--config PRESET] [--behind] [key=value ...]
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from amtc.envs.car import ACTION_HIGH
from amtc.envs.goal_reaching import GoalReachingEnv
from amtc.experiment.builders import make_eval_sets
from amtc.experiment.evaluation import EvalCase
from amtc.runs.config import load_config
from benchmarks.learning.reference_policies import preset_arguments

TURN_THROTTLES = (0.3, 0.5, 0.7, 1.0)
TURN_STEPS = tuple(range(0, 61, 6))
PURSUIT_THROTTLES = (0.8, 1.0)
PURSUIT_GAIN = 4.0
"""Steering angle (rad) per radian of bearing while pursuing."""


def bearing(x: float, y: float, yaw: float, goal_x: float, goal_y: float) -> float:
    """The goal's bearing seen from a car at (x, y) heading ``yaw`` (rad, left positive)."""
    return math.remainder(math.atan2(goal_y - y, goal_x - x) - yaw, 2 * math.pi)


def state_bearing(state: np.ndarray) -> float:
    """:func:`bearing` from a student state [x, y, roll/pi, pitch/pi, yaw/pi, vx, vy, gx, gy]."""
    return bearing(state[0], state[1], state[4] * math.pi, state[7], state[8])


def attempt(env: GoalReachingEnv, case: EvalCase, turn_throttle: float, turn_steps: int, side: int,
            pursuit_throttle: float) -> int | None:
    """One manoeuvre on one case: the steps it took to reach the goal, or None if it did not."""
    lock = float(ACTION_HIGH[1])
    observation, _ = env.reset(options={"layout": case.layout, "pose": case.start, "goal": case.goal})
    for step in range(env.max_steps):
        if step < turn_steps:
            action = (turn_throttle, side * lock)
        else:
            action = (pursuit_throttle, float(np.clip(PURSUIT_GAIN * state_bearing(observation["state"]), -lock, lock)))
        observation, _, terminated, truncated, info = env.step(np.array(action, dtype=np.float32))
        if terminated or truncated:
            return step + 1 if info["success"] else None
    return None


def off_heading(case: EvalCase) -> float:
    """How far (rad, 0 to pi) the case's goal lies off its start heading."""
    return abs(bearing(*case.start, *case.goal))


def is_behind(case: EvalCase) -> bool:
    """Whether the case's goal lies behind the car: more than 120 degrees off the start heading."""
    return off_heading(case) > math.radians(120)


def family(turning_only: bool = False) -> list[tuple[float, int, int, float]]:
    """The manoeuvres (turn throttle, turn steps, side, pursuit throttle), shortest turns first;
    plain pursuit (no turn) once, unless ``turning_only``."""
    manoeuvres = itertools.product(TURN_THROTTLES, TURN_STEPS, (1, -1), PURSUIT_THROTTLES)
    kept = (m for m in manoeuvres if m[1] > 0 or (not turning_only and m[0] == TURN_THROTTLES[0] and m[2] == 1))
    return sorted(kept, key=lambda manoeuvre: manoeuvre[1])


def _env(max_steps: int, success_radius: float) -> GoalReachingEnv:
    return GoalReachingEnv(layout="empty", max_steps=max_steps, success_radius=success_radius, spawn_margin=0.5)


def reachable(cases: Sequence[EvalCase], max_steps: int, success_radius: float) -> np.ndarray:
    """bool (len(cases),): whether some manoeuvre of the family reaches each case's goal."""
    env, manoeuvres = _env(max_steps, success_radius), family()
    try:
        return np.array([any(attempt(env, case, *manoeuvre) is not None for manoeuvre in manoeuvres)
                         for case in cases])
    finally:
        env.close()


def margins(cases: Sequence[EvalCase], max_steps: int, success_radius: float) -> list[tuple[int, int | None]]:
    """For each case: (how many of the family's turning manoeuvres reach its goal, the fewest
    steps any of them takes, or None)."""
    env, manoeuvres = _env(max_steps, success_radius), family(turning_only=True)
    try:
        results = []
        for case in cases:
            steps = [s for s in (attempt(env, case, *m) for m in manoeuvres) if s is not None]
            results.append((len(steps), min(steps) if steps else None))
        return results
    finally:
        env.close()


def measure(preset: str | None = None, overrides: Sequence[str] = ()) -> dict[str, dict[str, float]]:
    """Per evaluation set: the reachable share, and the share of goals more than 120 degrees off
    the start heading (behind the car) with their reachable share."""
    config = load_config(preset, overrides)
    results = {}
    for name, cases in make_eval_sets(config).items():
        hit = reachable(cases, config.eval.max_steps, config.game.success_radius)
        behind = np.array([is_behind(case) for case in cases])
        results[name] = {"reachable": float(hit.mean()), "behind": float(behind.mean()),
                         "behind_reachable": float(hit[behind].mean()) if behind.any() else math.nan}
    return results


def behind_margins(preset: str | None = None, overrides: Sequence[str] = ()) -> list[dict[str, float]]:
    """For each goal of the held-out set (``train``) behind the car (> 120 degrees off the start
    heading): its bearing (degrees), distance (m) and :func:`margins`."""
    config = load_config(preset, overrides)
    cases = [case for case in make_eval_sets(config)["train"] if is_behind(case)]
    rows = []
    for case, (count, fewest) in zip(cases, margins(cases, config.eval.max_steps, config.game.success_radius)):
        rows.append({"bearing": math.degrees(off_heading(case)), "distance": case.distance,
                     "manoeuvres": count, "fewest_steps": fewest})
    return rows


def main() -> None:
    args = preset_arguments(__doc__.splitlines()[0], ("behind", "also list how many manoeuvres reach each held-out "
                                                                "goal behind the car, and in how few steps"))
    print("| held-out set | reachable | goals behind the car (> 120 deg) | of those reachable |\n|---|---|---|---|")
    for name, r in measure(args.config, args.overrides).items():
        print(f"| {name} | {r['reachable']:.2f} | {r['behind']:.2f} | {r['behind_reachable']:.2f} |")
    if args.behind:
        total = len(family(turning_only=True))
        print(f"\n| held-out goal behind: bearing (deg), distance (m) | turning manoeuvres that reach it (of {total}) "
              "| fewest steps |\n|---|---|---|")
        for row in sorted(behind_margins(args.config, args.overrides), key=lambda r: -r["manoeuvres"]):
            fewest = "-" if row["fewest_steps"] is None else row["fewest_steps"]
            print(f"| {row['bearing']:.0f}, {row['distance']:.2f} | {row['manoeuvres']} | {fewest} |")


if __name__ == "__main__":
    main()
