"""The command lines: ``python -m amtc.train`` and ``python -m amtc.evaluate``.

``python -m amtc.train [--config PRESET_OR_PATH] [key=value ...] [--out DIR] [--resume RUN_DIR]``
(the ``key=value`` overrides may come before, between or after the options)

``python -m amtc.evaluate RUN_DIR [--gif PATH.gif] [--layout FILE.yaml ...]`` builds the student
from the run's saved config and torch thread count, loads the newest checkpoint (or, with
``--pretrained NAME`` instead of RUN_DIR, a student shipped with amtc), and prints a
table of success rate (per attempt), mean final distance and mean steps to the goal on the
held-out goals, the racetrack and the test sets (the figures of the run's metrics.csv for that
checkpoint), or on reachable goals drawn in a layout file, with the deterministic policy (no
exploration noise). ``--gif`` also saves a GIF of a few attempts. It only reads the run folder.

Both log through :func:`setup_logging`, so log lines and the progress bar do not mix.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import shlex
import sys
from pathlib import Path

from tqdm import tqdm

from amtc.envs.worlds import ENTRY_POINT_GROUP, MissingExtraError, WorldImportError, import_world_module, world_names
from amtc.runs.config import config_to_dict, load_config, preset_names, resolve_device
from amtc.runs.files import UserError
from amtc.runs.run_dir import CHECKPOINT_DIR, TENSORBOARD_DIR, RunDir
from amtc.runs.sections import ConfigError, key_descriptions

logger = logging.getLogger("amtc")

# torch, torchrl and pybullet are imported by the commands that use them, not at import time,
# so that ``--help`` and argument errors answer at once.


def _config_keys_help() -> str:
    """Every config key with its value in the default preset and its meaning, for ``--help``."""
    def flatten(data: dict, prefix: str = ""):
        for key, value in data.items():
            if isinstance(value, dict):
                yield from flatten(value, f"{prefix}{key}.")
            else:
                yield f"{prefix}{key}", "null" if value is None else value

    descriptions = key_descriptions()
    lines = [f"{key}={value}" for key, value in flatten(config_to_dict(load_config(None)))]
    width = max(len(line) for line in lines) + 2
    return "\n".join(f"  {line:<{width}}{descriptions[line.split('=')[0]]}" for line in lines)


IMPORT_HELP = ("a module (a name, or a .py file) to import first, where a world of one's own registers; "
               "repeat for more (installed plugins need none)")


def import_world_modules(argv: list[str] | None) -> list[str]:
    """Import the ``--import`` targets of ``argv`` before anything reads a world's name (a preset, a
    run's config, ``--help``'s list of worlds); returns them as a config's ``imports`` records them
    (a file by its absolute path)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--import", dest="imports", action="append", default=[])
    recorded = []
    for target in parser.parse_known_args(argv)[0].imports:
        try:
            recorded.append(import_world_module(target))
        except ImportError as error:
            raise UserError(f"--import {target}: {error}") from error
    return recorded


def _worlds_help() -> str:
    """The worlds a config may name here, for ``--help``."""
    return ", ".join(world_names())


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m amtc.train",
        description="Train teachers and a student (Adversarial Multi-Teacher Curriculum Design).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"presets: {', '.join(preset_names())}\n"
               f"worlds (game.world): {_worlds_help()}; a world of one's own: --import MODULE, or an "
               f"installed package's {ENTRY_POINT_GROUP!r} entry point (docs/world.md)\n\n"
               "overrides: dotted keys, e.g. td3.lr=1e-3 game.n_teachers=2 bc.target=trace;\n"
               "the keys, with their values in the default preset:\n"
               + _config_keys_help(),
    )
    parser.add_argument("--config", default=None, help="a preset name or a YAML file (default: default)")
    parser.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                        help=IMPORT_HELP)
    parser.add_argument("--out", default=None, help="run folder (default: runs/<preset>-seed<seed>)")
    parser.add_argument("--resume", default=None, metavar="RUN_DIR",
                        help="continue a stopped run from its newest checkpoint")
    parser.add_argument("overrides", nargs="*", metavar="key=value",
                        help="config overrides, before or after the options")
    return parser.parse_intermixed_args(argv)


class _TqdmHandler(logging.Handler):
    """Writes each record through ``tqdm.write`` to stderr, so a log line never lands on a
    progress bar: the bar is cleared, the line written, the bar drawn again below it."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # noqa: BLE001 - logging's own contract: a handler reports, never raises
            self.handleError(record)


THIRD_PARTY_LOGGERS = ("torchrl",)
"""Libraries that install their own console handler; their lines go through ours instead."""


def setup_logging(level: int = logging.INFO) -> None:
    """amtc's log lines from ``level``, other libraries' from WARNING, all through tqdm.

    Call it after importing torchrl: torchrl replaces its logger's handlers at import time.
    """
    root = logging.getLogger()
    if not any(isinstance(handler, _TqdmHandler) for handler in root.handlers):
        handler = _TqdmHandler()
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        root.addHandler(handler)
    root.setLevel(logging.WARNING)
    logging.getLogger("amtc").setLevel(level)
    for name in THIRD_PARTY_LOGGERS:
        third_party = logging.getLogger(name)
        third_party.setLevel(logging.WARNING)
        for handler in list(third_party.handlers):
            third_party.removeHandler(handler)
        third_party.propagate = True


def _run_summary(path: Path) -> str:
    """Where a finished run is, what its checkpoints take on disk, and what to do with it next."""
    kept = sorted((path / CHECKPOINT_DIR).glob("episode_*.pt"))
    size = sum(file.stat().st_size for file in kept)
    folder = shlex.quote(str(path))
    lines = [
        f"run written to {path}",
        f"  checkpoints kept: {len(kept)} ({size / 1e6:.1f} MB) in {path / CHECKPOINT_DIR}",
        f"  evaluate it:       python -m amtc.evaluate {folder}",
        f"  make its GIF:      python -m amtc.evaluate {folder} "
        f"--gif {shlex.quote(str(path / 'attempts.gif'))}",
    ]
    if (path / TENSORBOARD_DIR).is_dir():
        lines.append(f"  open TensorBoard:  tensorboard --logdir {shlex.quote(str(path / TENSORBOARD_DIR))}")
    return "\n".join(lines)


def _extension(overrides: list[str]) -> int | None:
    """The ``episodes=N`` of ``--resume DIR episodes=N``, the one override a resumed run takes."""
    if not overrides:
        return None
    key, _, value = overrides[0].partition("=")
    if len(overrides) == 1 and key.strip() == "episodes":
        try:
            return int(value)
        except ValueError:
            pass
    raise UserError(f"--resume takes the run folder and at most episodes=N (to extend the run), "
                    f"got {' '.join(overrides)}: a resumed run keeps its saved config")


def _load_config(args: argparse.Namespace):
    try:
        return load_config(args.config, overrides=args.overrides)
    except FileNotFoundError as error:
        raise UserError(str(error)) from error


USER_ERRORS = (UserError, ConfigError, MissingExtraError, WorldImportError)
"""What a user can fix, which the commands report as one ``error: ...`` line and exit 2."""

INTERRUPTED = 130
"""The exit status of a command stopped by Ctrl-C (128 + SIGINT), as shells report it."""


def train_main(argv: list[str] | None = None) -> int:
    """``python -m amtc.train``: exit 0 when the run finished, 130 when stopped, 2 on a user error
    (config, paths, run folder, checkpoints, lock, disk, a world's missing extra or module) with
    ``error: ...`` and no traceback."""
    try:
        imports = import_world_modules(argv)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    args = parse_args(argv)
    args.imports = imports
    try:
        return _train(args)
    except KeyboardInterrupt:
        if args.resume:
            print(f"stopped before training went on; the run is as it was: python -m amtc.train --resume "
                  f"{shlex.quote(args.resume)}", file=sys.stderr)
        else:
            print("stopped before the first checkpoint; the same command starts the run again", file=sys.stderr)
        return INTERRUPTED


def _train(args: argparse.Namespace) -> int:
    from amtc.experiment.train import train

    setup_logging(logging.INFO)

    try:
        if args.resume:
            if args.config or args.out:
                raise UserError("--resume takes only the run folder (and episodes=N); its saved config is used")
            path, finished = train(None, args.resume, resume=True, episodes=_extension(args.overrides))
        else:
            config = _load_config(args)
            config = dataclasses.replace(config, imports=tuple(dict.fromkeys((*config.imports, *args.imports))))
            out = args.out or f"runs/{Path(args.config or 'default').stem}-seed{config.seed}"
            path, finished = train(config, out)
    except USER_ERRORS as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not finished:
        logger.info("stopped; continue with: python -m amtc.train --resume %s", path)
        return INTERRUPTED
    logger.info("%s", _run_summary(Path(path)))
    return 0


LAYOUT_OPTIONS = ("goals", "seed", "min_distance", "max_distance", "max_steps")


def _count(text: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {least}, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"expected an integer >= {least}, got {value}")
    return value


def _positive_int(text: str) -> int:
    return _count(text, 1)


def _seed(text: str) -> int:
    return _count(text, 0)


def _evaluate_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m amtc.evaluate",
        description="Evaluate a run's newest checkpoint (read only), or a student shipped with amtc "
                    "(--pretrained), on its held-out goals and the racetrack, or on goals drawn in an "
                    "obstacle layout of your own.",
    )
    parser.add_argument("run_dir", nargs="?", default=None, help="a run folder written by python -m amtc.train")
    parser.add_argument("--pretrained", default=None, metavar="NAME",
                        help="evaluate a student shipped with amtc instead of a run folder "
                             "(default: the default preset's; cpu-random: the random layout's)")
    parser.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                        help=IMPORT_HELP + "; a run records those it was trained with")
    parser.add_argument("--gif", default=None, metavar="PATH.gif",
                        help="also save a GIF of the first attempts of each set here")
    parser.add_argument("--gif-attempts", type=_positive_int, default=3, metavar="N",
                        help="attempts per set in the GIF (default: 3)")
    layout = parser.add_argument_group(
        "your own layout (the car world)", "--layout FILE.yaml: a YAML list of boxes, each {x, y, size_x, "
        "size_y} in metres inside the car's arena (|x|, |y| < 11); goals are drawn reachable in it. Other "
        "worlds have their own obstacles and refuse it.")
    layout.add_argument("--layout", default=None, metavar="FILE.yaml",
                        help="evaluate on this layout instead of the held-out sets")
    layout.add_argument("--goals", type=_positive_int, default=None, metavar="N",
                        help="attempts (default: the run's eval.train_goals)")
    layout.add_argument("--seed", type=_seed, default=None, metavar="S",
                        help="seed of the starts and goals (default: the run's eval.seed)")
    layout.add_argument("--min-distance", type=float, default=2.0, metavar="M",
                        help="least start-to-goal distance in metres (default: 2)")
    layout.add_argument("--max-distance", type=float, default=None, metavar="M",
                        help="largest start-to-goal distance in metres "
                             "(default: the run's eval.max_goal_distance)")
    layout.add_argument("--max-steps", type=_positive_int, default=None, metavar="N",
                        help="steps an attempt may take (default: the run's eval.max_steps)")
    return parser


def _layout_set(args: argparse.Namespace, config) -> tuple[str, tuple]:
    """The name and the cases of ``--layout``: reachable starts and goals drawn in the file's boxes."""
    from amtc.envs.reachability import free_cells
    from amtc.experiment.evaluation import make_eval_cases
    from amtc.experiment.layout_file import LayoutFileError, read_layout

    radius = config.game.success_radius
    if not (math.isfinite(args.min_distance) and args.min_distance > radius):
        raise UserError(f"--min-distance ({args.min_distance} m) must exceed the run's success "
                        f"radius ({radius} m)")
    max_distance = config.eval.max_goal_distance if args.max_distance is None else args.max_distance
    if max_distance is not None and not max_distance > args.min_distance:
        raise UserError(f"the largest goal distance ({max_distance} m: --max-distance, or the run's "
                        f"eval.max_goal_distance) must exceed --min-distance ({args.min_distance} m)")
    layout = read_layout(args.layout)
    if not free_cells(layout).any():
        raise LayoutFileError(f"layout file {args.layout}: the boxes leave no room for the car to drive")
    try:
        cases = make_eval_cases(
            layout, args.goals or config.eval.train_goals,
            config.eval.seed if args.seed is None else args.seed,
            success_radius=radius, min_distance=args.min_distance, max_distance=max_distance,
        )
    except ValueError as error:
        raise LayoutFileError(f"layout file {args.layout}: no reachable goal could be drawn: "
                              f"{error}") from error
    return Path(args.layout).name, cases


def _print_table(source: str, results: dict, titles: dict) -> None:
    print(f"{source}\n")
    print("| goals | attempts | success rate | final distance (m) | steps to goal |")
    print("|---|---|---|---|---|")
    for name, result in results.items():
        steps = "-" if math.isnan(result.steps_to_goal) else f"{result.steps_to_goal:.1f}"
        print(f"| {titles.get(name, name)} | {result.n_attempts} | {result.success_rate:.3f} | "
              f"{result.final_distance:.2f} | {steps} |")


def _evaluated_student(args: argparse.Namespace):
    """The actor to evaluate, its config and a line saying where it came from: the run folder's
    newest checkpoint, or a shipped student (``--pretrained``, on the CPU)."""
    if (args.run_dir is None) == (args.pretrained is None):
        raise UserError("give either a run folder or --pretrained NAME")
    if args.pretrained is not None:
        from amtc.experiment.pretrained import pretrained

        student = pretrained(args.pretrained)
        info = student.info
        return student.actor, student.config, (
            f"pretrained student {student.name!r}: episode {info['episode']} of `{info['command']}` "
            f"(commit {info['commit']})")
    run = RunDir.open(args.run_dir, read_only=True)
    device = resolve_device(run.config)
    from amtc.experiment.checkpoint import load_student

    student, checkpoint = load_student(run, device)
    return student.actor, run.config, f"run {run.path}, checkpoint after episode {checkpoint.episode}"


def evaluate_main(argv: list[str] | None = None) -> int:
    """``python -m amtc.evaluate``: exit 0, or 2 on a user error (run folder, checkpoint, layout
    file, GIF path) with ``error: ...``; it reads the run folder and writes nothing in it."""
    try:
        import_world_modules(argv)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    parser = _evaluate_parser()
    args = parser.parse_intermixed_args(argv)
    try:
        return _evaluate(parser, args)
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
        return INTERRUPTED


def _evaluate(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import torch

    from amtc.experiment.builders import EVAL_SET_TITLES, evaluate, make_eval_sets
    from amtc.experiment.evaluation import check_gif_path, save_attempts_gif

    setup_logging(logging.WARNING)
    try:
        given = [f"--{name.replace('_', '-')}" for name in LAYOUT_OPTIONS
                 if getattr(args, name) != parser.get_default(name)]
        if given and args.layout is None:
            raise UserError(f"{', '.join(given)} need --layout")
        gif = check_gif_path(args.gif) if args.gif else None
        actor, config, source = _evaluated_student(args)
        if args.layout is not None and config.game.world != "car":
            raise UserError(f"--layout is an obstacle file for the car world; this student plays in "
                            f"{config.game.world}, whose layout is its own")
        if args.layout is None:
            sets, max_steps = make_eval_sets(config, test=True), config.eval.max_steps
        else:
            name, cases = _layout_set(args, config)
            sets, max_steps = {name: cases}, args.max_steps or config.eval.max_steps
        torch.set_num_threads(config.threads)
        device = next(actor.parameters()).device
        results = evaluate(actor, sets, config, device, max_steps=max_steps)
        _print_table(source, results, EVAL_SET_TITLES)
        if gif is not None:
            shown = {EVAL_SET_TITLES.get(name, name): cases[: args.gif_attempts]
                     for name, cases in sets.items()}
            save_attempts_gif(actor, shown, gif, max_steps=max_steps, success_radius=config.game.success_radius,
                              device=device, world=config.game.world, maze=config.game.maze)
            print(f"\nGIF saved to {gif}")
    except USER_ERRORS as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0
