"""Students trained by amtc's presets, shipped inside the package: see one act without training.

``amtc.pretrained("default")`` returns a :class:`PretrainedStudent`, a policy that maps the
student's observation (``{"state", "occupancy"}``, as ``amtc/GoalReaching-v0`` and the student of
``teacher_student_v0`` give it) to an action, without exploration noise::

    import gymnasium as gym, amtc
    student = amtc.pretrained("default")
    env = gym.make("amtc/GoalReaching-v0", layout="empty", max_steps=90)
    observation, info = env.reset(seed=0)
    observation, reward, terminated, truncated, info = env.step(student(observation))

Each student is two small files in ``amtc/students/``: ``NAME.pt``, the actor's weights alone (no
critics, optimisers or replay buffers), and ``NAME.yaml``, what they came from: the run's whole
config (which fixes the network), the commit of the code that trained it, the command that
trained it, the checkpoint's episode and its success on the run's held-out and test sets,
measured when the files were written. Regenerate one from a finished run folder with::

    python -m amtc.experiment.pretrained RUN_DIR NAME --commit SHA --command "python -m amtc.train ..."

It refuses, before the evaluation and writing nothing, a NAME already there (``--force`` replaces it), a
run short of its end (``--unfinished`` exports it; the YAML records ``finished``), a NAME that breaks
:data:`NAME_RULE` and a folder it cannot write. ``docs/pretrained.md`` lists what a student refuses.

``python -m amtc.evaluate --pretrained NAME [--gif FILE]`` evaluates a shipped student.
"""

from __future__ import annotations

import argparse
import errno
import io
import logging
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from amtc.envs.worlds import MAP_PIXELS
from amtc.runs.config import config_from_dict, config_to_dict
from amtc.runs.files import UserError, atomic_write_bytes, write_error
from amtc.runs.sections import Config, ConfigError

logger = logging.getLogger(__name__)

STUDENTS_DIR = Path(__file__).resolve().parents[1] / "students"
"""The shipped students: ``amtc/students/NAME.pt`` and ``NAME.yaml``."""

NAME_RULE = "[A-Za-z0-9][A-Za-z0-9_-]*"
"""What a student's name is, in the exporter and in :func:`pretrained` alike: a plain file name
(a letter or digit, then letters, digits, '_' and '-'), so that no name reaches outside its folder."""


def check_name(name: str, folder: str | Path = STUDENTS_DIR) -> str:
    """``name``, or a :class:`UserError` naming :data:`NAME_RULE` and the students in ``folder``."""
    if isinstance(name, str) and re.fullmatch(NAME_RULE, name):
        return name
    raise UserError(f"a student's name is a letter or digit, then letters, digits, '_' and '-' ({NAME_RULE}), "
                    f"never a path: got {name!r} (students in {folder}: {', '.join(_names(Path(folder))) or 'none'})")


def _names(folder: Path) -> list[str]:
    """The students in ``folder``: ``NAME.pt`` with its ``NAME.yaml``, NAME following the rule."""
    return sorted(path.stem for path in folder.glob("*.pt")
                  if re.fullmatch(NAME_RULE, path.stem) and path.with_suffix(".yaml").is_file())


def check_device(device: torch.device | str) -> torch.device:
    """``device`` as a torch device this torch can use, or a :class:`UserError` saying why not (torch
    itself fails on CUDA only when the weights are moved, with an AssertionError)."""
    try:
        resolved = torch.device(device)
    except (RuntimeError, TypeError) as error:
        raise UserError(f"not a torch device: {device!r} (a torch.device, or a name such as 'cpu', 'cuda' "
                        f"or 'cuda:0')") from error
    if resolved.type == "cuda" and not torch.cuda.is_available():
        raise UserError(f"device {str(resolved)!r} asked for, but CUDA is not available to this torch "
                        f"({torch.__version__}); use device='cpu'")
    if resolved.type == "cuda" and resolved.index is not None and resolved.index >= torch.cuda.device_count():
        raise UserError(f"device {str(resolved)!r} asked for, but CUDA has {torch.cuda.device_count()} device(s)")
    if resolved.type == "mps" and not torch.backends.mps.is_available():
        raise UserError(f"device {str(resolved)!r} asked for, but MPS is not available to this torch")
    return resolved


def student_view(config: Config) -> tuple[int, int]:
    """The student's state size and map channels in the run's world (9 and 3 for the car)."""
    from amtc.experiment.builders import run_world
    from amtc.rollout.rows import view_shapes

    return view_shapes(run_world(config))["student"]


def make_student_actor(config: Config, device: torch.device | str = "cpu") -> TensorDictModule:
    """A fresh student actor with the run's network: what a student checkpoint's actor loads into."""
    from amtc.experiment.builders import make_network, run_world
    from amtc.learning.networks import make_actor

    state_dim, channels = student_view(config)
    return make_actor(state_dim=state_dim, map_channels=channels, network=make_network(config), device=device,
                      world=run_world(config))


@dataclass(frozen=True)
class PretrainedStudent:
    """A trained student's actor with the config it was trained under and where it came from.

    Call it on one observation (``state`` (9,) for the car, ``occupancy`` (3, 75, 75)) for one
    action (2,), or on a batch (leading dimension B) for (B, 2) actions: float32, inside the action box.
    An input it cannot act on is a ``ValueError`` saying what is wrong (:func:`observation_tensors`).
    """

    name: str
    actor: TensorDictModule
    config: Config
    info: dict[str, Any]

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        state_dim, channels = student_view(self.config)
        state, occupancy = observation_tensors(observation, state_dim, channels)
        single = state.ndim == 1
        if single:
            state, occupancy = state.unsqueeze(0), occupancy.unsqueeze(0)
        device = next(self.actor.parameters()).device
        batch = TensorDict({"state": state, "occupancy": occupancy}, batch_size=[state.shape[0]]).to(device)
        with torch.no_grad():
            action = self.actor(batch).get("action").to("cpu").numpy()
        return action[0] if single else action

    @property
    def held_out_success(self) -> float:
        """The success rate on the run's held-out goals recorded when the files were written."""
        return float(self.info["success"]["train"])


def _observation_array(observation: dict[str, np.ndarray], key: str) -> np.ndarray:
    try:
        value = observation[key]
    except (KeyError, TypeError, IndexError) as error:
        raise ValueError("a student observation is a dict with 'state' and 'occupancy' arrays "
                         f"(amtc/GoalReaching-v0's default form), got {type(observation).__name__}") from error
    try:
        return np.asarray(value)
    except (ValueError, TypeError) as error:
        raise ValueError(f"the observation's {key!r} is not an array: {error}") from error


def observation_tensors(observation: dict[str, np.ndarray], state_dim: int, channels: int
                        ) -> tuple[torch.Tensor, torch.Tensor]:
    """The observation's float32 state and uint8 map as the actor takes them, once they are what the
    env gives: a real, finite state (S,) or (B, S), and a map (C, 75, 75) or (B, C, 75, 75) of 0 and 1.

    Anything else is a ``ValueError``: the network would turn it into a NaN action, a wrong one (a map
    of 255 or of another size, which a student that reads no map never notices) or a torch error deep down.
    """
    state, occupancy = _observation_array(observation, "state"), _observation_array(observation, "occupancy")
    if state.dtype.kind not in "iuf":
        raise ValueError(f"the state must be real numbers (a float or integer array), got dtype {state.dtype}")
    if occupancy.dtype.kind not in "biuf":
        raise ValueError(f"the occupancy map must be 0 and 1 (a uint8, bool, integer or float array), "
                         f"got dtype {occupancy.dtype}")
    if state.ndim not in (1, 2) or state.shape[-1] != state_dim:
        raise ValueError(f"expected state ({state_dim},) or (B, {state_dim}), got {state.shape}")
    expected_map = (*state.shape[:-1], channels, MAP_PIXELS, MAP_PIXELS)
    if occupancy.shape != expected_map:
        raise ValueError(f"expected occupancy {expected_map} (the world's {channels} maps of {MAP_PIXELS} x "
                         f"{MAP_PIXELS} cells) with state {state.shape}, got {occupancy.shape}")
    with np.errstate(over="ignore"):  # a value beyond float32 becomes inf, refused next
        state = np.asarray(state, dtype=np.float32)
    if not np.isfinite(state).all():
        raise ValueError(f"the state holds NaN or inf (as float32): {state[~np.isfinite(state)][:3].tolist()}")
    bad = occupancy[(occupancy != 0) & (occupancy != 1)]
    if bad.size:
        raise ValueError(f"the occupancy map must hold 0 or 1 in every cell, got values such as "
                         f"{np.unique(bad)[:3].tolist()}")
    return torch.as_tensor(state), torch.as_tensor(np.asarray(occupancy, dtype=np.uint8))


def available() -> list[str]:
    """The names of the shipped students."""
    return _names(STUDENTS_DIR)


def pretrained(name: str = "default", device: torch.device | str = "cpu", folder: str | Path | None = None
               ) -> PretrainedStudent:
    """The shipped student ``name`` (see :func:`available`), or one exported into ``folder``.

    ``name`` is a name (:data:`NAME_RULE`), never a path: ``folder`` says where else to look.
    """
    folder = STUDENTS_DIR if folder is None else Path(folder)
    check_name(name, folder)
    device = check_device(device)
    weights, info_file = folder / f"{name}.pt", folder / f"{name}.yaml"
    if not (weights.is_file() and info_file.is_file()):
        raise UserError(f"no pretrained student {name!r} in {folder} (there: {', '.join(_names(folder)) or 'none'})")
    info = yaml.safe_load(info_file.read_text())
    try:
        config = config_from_dict(info["config"])
    except (KeyError, TypeError, ConfigError) as error:
        raise UserError(f"{info_file} does not hold a valid config: {error}") from error
    actor = make_student_actor(config, device)
    try:
        actor.load_state_dict(torch.load(weights, map_location=device, weights_only=True))
    except (RuntimeError, OSError, ValueError) as error:
        raise UserError(f"{weights} does not fit the network of {info_file}: {error}") from error
    actor.eval()
    return PretrainedStudent(name=name, actor=actor, config=config, info=info)


def export_student(run_dir: str | Path, name: str, *, commit: str, command: str,
                   folder: str | Path = STUDENTS_DIR, force: bool = False, unfinished: bool = False) -> Path:
    """Write ``NAME.pt`` and ``NAME.yaml`` from the run's newest checkpoint into ``folder``.

    The success rates recorded are measured here, on the run's own held-out and test sets, so that they
    are exactly what :func:`pretrained` then reaches. Returns the weights' path.

    Refused with a :class:`UserError`, before the evaluation and with nothing written: a name that breaks
    :data:`NAME_RULE`; a name already in ``folder`` unless ``force`` (a shipped student is not lost by a
    typo); a run whose newest checkpoint is short of its end unless ``unfinished`` (the YAML records
    ``finished`` either way); a ``folder`` that cannot be created or written.
    """
    from amtc.experiment.builders import evaluate, make_eval_sets
    from amtc.experiment.checkpoint import load_student
    from amtc.experiment.train_state import end_reached
    from amtc.runs.run_dir import RunDir

    folder = Path(folder)
    check_name(name, folder)
    weights, info_file = folder / f"{name}.pt", folder / f"{name}.yaml"
    if not force and (weights.exists() or info_file.exists()):
        raise UserError(f"{folder} already holds a student {name!r} ({weights.name} or {info_file.name}): "
                        f"pick another name, or pass --force to replace it")
    run = RunDir.open(run_dir, read_only=True)
    config = run.config
    torch.set_num_threads(config.threads)
    student, checkpoint = load_student(run, "cpu")
    episode = checkpoint.episode
    finished = end_reached(config, checkpoint.data["state"]["episodes"], checkpoint.data["state"]["env_steps"])
    if not finished:
        budget = "" if config.env_steps is None else f" and {config.env_steps} env steps"
        if not unfinished:
            raise UserError(f"{run.path} is not finished: its newest checkpoint is after episode {episode} of its "
                            f"{config.episodes} episodes{budget}; resume it to its end (python -m amtc.train "
                            f"--resume {run.path}), or pass --unfinished to export it as it is")
        logger.warning("%s is not finished (episode %d of %d): exporting it as it is", run.path, episode,
                       config.episodes)
    _check_writable(folder)
    results = evaluate(student.actor, make_eval_sets(config, test=True), config, torch.device("cpu"))
    buffer = io.BytesIO()
    torch.save(student.actor.state_dict(), buffer)
    info = {
        "name": name,
        "commit": commit,
        "command": command,
        "episode": episode,
        "episodes": config.episodes,
        "finished": finished,
        "success": {set_name: result.success_rate for set_name, result in results.items()},
        "final_distance": {set_name: round(result.final_distance, 4) for set_name, result in results.items()},
        "config": config_to_dict(config),
    }
    atomic_write_bytes(weights, buffer.getvalue())
    atomic_write_bytes(info_file, yaml.safe_dump(info, sort_keys=False).encode())
    logger.info("wrote %s: episode %d, success %s", weights, episode, info["success"])
    return weights


def _check_writable(folder: Path) -> None:
    """Create ``folder`` and write a temp file in it, so that a place that cannot take the student
    fails before the evaluation, not after it."""
    try:
        if folder.exists() and not folder.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, "it is a file, not a folder")
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise write_error(folder, error) from error


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m amtc.experiment.pretrained",
        description="Write a run's student (its newest checkpoint's actor) as a shipped pretrained student.",
    )
    parser.add_argument("run_dir", help="a finished run folder of python -m amtc.train")
    parser.add_argument("name", help=f"the student's name ({NAME_RULE}), e.g. default")
    parser.add_argument("--commit", required=True, help="the commit of the code that trained the run")
    parser.add_argument("--command", required=True, help="the command that trained the run")
    parser.add_argument("--folder", default=str(STUDENTS_DIR), help=f"where to write (default: {STUDENTS_DIR})")
    parser.add_argument("--force", action="store_true", help="replace a student of that name in the folder")
    parser.add_argument("--unfinished", action="store_true",
                        help="export a run that has not reached its end (the YAML records finished: false)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        export_student(args.run_dir, args.name, commit=args.commit, command=args.command, folder=args.folder,
                       force=args.force, unfinished=args.unfinished)
    except (UserError, ConfigError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
