"""The command lines: ``python -m amtc.train`` and ``python -m amtc.evaluate``.

``python -m amtc.train [--config PRESET_OR_PATH] [key=value ...] [--out DIR] [--resume RUN_DIR]``

``python -m amtc.evaluate RUN_DIR [--gif PATH]`` builds the student from the run's saved config,
loads the newest checkpoint, and prints a table of success rate (per attempt), mean final
distance and mean steps to the goal on the held-out goals and on the racetrack, with the
deterministic policy (no exploration noise). ``--gif PATH`` also saves a GIF of a few attempts.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import torch

from amtc.experiment.builders import evaluate, make_agents, make_eval_sets
from amtc.experiment.config import config_to_dict, load_config, preset_names, resolve_device
from amtc.experiment.evaluation import save_attempts_gif
from amtc.experiment.run_dir import RunDir
from amtc.experiment.train import train
from amtc.rollout.rows import STUDENT_GROUP

logger = logging.getLogger("amtc")


def _config_keys_help() -> str:
    """Every config key with its value in the default preset, one per line, for ``--help``."""
    def flatten(data: dict, prefix: str = ""):
        for key, value in data.items():
            if isinstance(value, dict):
                yield from flatten(value, f"{prefix}{key}.")
            else:
                yield f"  {prefix}{key}={'null' if value is None else value}"
    return "\n".join(flatten(config_to_dict(load_config(None))))


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m amtc.train",
        description="Train teachers and a student (Adversarial Multi-Teacher Curriculum Design).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"presets: {', '.join(preset_names())}\n\n"
               "overrides: dotted keys, e.g. td3.lr=1e-3 game.n_teachers=2 bc.target=trace;\n"
               "the keys, with their values in the default preset (amtc/experiment/config.py documents them):\n"
               + _config_keys_help(),
    )
    parser.add_argument("--config", default=None, help="a preset name or a YAML file (default: default)")
    parser.add_argument("--out", default=None, help="run folder (default: runs/<preset>-seed<seed>)")
    parser.add_argument("--resume", default=None, metavar="RUN_DIR",
                        help="continue a stopped run from its newest checkpoint")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    return parser.parse_args(argv)


def train_main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)
    try:
        if args.resume:
            if args.config or args.overrides or args.out:
                raise ValueError("--resume takes only the run folder; its saved config is used")
            path, finished = train(None, args.resume, resume=True)
        else:
            config = load_config(args.config, overrides=args.overrides)
            out = args.out or f"runs/{Path(args.config or 'default').stem}-seed{config.seed}"
            path, finished = train(config, out)
    except (ValueError, FileNotFoundError, FileExistsError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not finished:
        logger.info("stopped; continue with: python -m amtc.train --resume %s", path)
        return 130
    logger.info("run written to %s", path)
    return 0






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


def evaluate_main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING)
    parser = argparse.ArgumentParser(prog="python -m amtc.evaluate", description="Evaluate a run's newest checkpoint on the held-out goals.")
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


