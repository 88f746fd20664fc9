"""Evaluate a run's last checkpoint on the held-out goals: ``python -m amtc.evaluate RUN_DIR``.

Builds the student from the run's saved config, loads the newest checkpoint, and prints a table
of success rate (per attempt), mean final distance and mean steps to the goal on the training
layout distribution and on the racetrack, with the deterministic policy (no exploration noise).
``--gif PATH`` also saves a GIF of a few racetrack and training attempts.
"""

from __future__ import annotations

import argparse
import logging
import sys

import torch

from amtc.collection import STUDENT_GROUP
from amtc.config import resolve_device
from amtc.evaluation import save_attempts_gif
from amtc.run_dir import RunDir
from amtc.train import evaluate, make_agents, make_eval_sets

logger = logging.getLogger("amtc.evaluate")


def load_student(run: RunDir, device: torch.device):
    """The student actor of the run's newest checkpoint (and its episode)."""
    latest = run.latest_checkpoint()
    if latest is None:
        raise FileNotFoundError(f"{run.checkpoints} holds no checkpoint to evaluate")
    episode, path = latest
    try:
        checkpoint = torch.load(path, map_location=device, weights_only=False)
        agents = make_agents(run.config, device)
        agents[STUDENT_GROUP].load_state_dict(checkpoint["agents"][STUDENT_GROUP])
    except Exception as error:
        raise ValueError(f"checkpoint {path} could not be loaded: {error}") from error
    return agents, episode


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING)
    parser = argparse.ArgumentParser(prog="python -m amtc.evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="a run folder written by python -m amtc.train")
    parser.add_argument("--gif", default=None, help="also save a GIF of a few attempts here")
    parser.add_argument("--gif-attempts", type=int, default=3)
    args = parser.parse_args(argv)
    try:
        run = RunDir.open(args.run_dir)
        device = resolve_device(run.config)
        agents, episode = load_student(run, device)
    except (FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    eval_sets = make_eval_sets(run.config)
    actor = agents[STUDENT_GROUP].actor
    results = evaluate(actor, eval_sets, run.config, device)
    print(f"run {run.path}, checkpoint after episode {episode}\n")
    print("| goals | attempts | success rate | final distance (m) | steps to goal |")
    print("|---|---|---|---|---|")
    for name, result in results.items():
        print(f"| {name} | {result.n_attempts} | {result.success_rate:.3f} | "
              f"{result.final_distance:.2f} | {result.steps_to_goal:.1f} |")
    if args.gif:
        cases = [case for cases in eval_sets.values() for case in cases[: args.gif_attempts]]
        path = save_attempts_gif(actor, cases, args.gif,
                                 max_steps=run.config.eval.max_steps,
                                 success_radius=run.config.game.success_radius, device=device)
        print(f"\nGIF saved to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
