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

``python -m amtc.evaluate --pretrained NAME [--gif FILE]`` evaluates a shipped student.
"""

from __future__ import annotations

import argparse
import io
import logging
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from amtc.experiment.config import Config, ConfigError, config_from_dict, config_to_dict
from amtc.experiment.files import UserError, atomic_write_bytes

logger = logging.getLogger(__name__)

STUDENTS_DIR = Path(__file__).resolve().parents[1] / "students"
"""The shipped students: ``amtc/students/NAME.pt`` and ``NAME.yaml``."""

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
    """

    name: str
    actor: TensorDictModule
    config: Config
    info: dict[str, Any]

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        try:
            state = torch.as_tensor(np.asarray(observation["state"], dtype=np.float32))
            occupancy = torch.as_tensor(np.asarray(observation["occupancy"], dtype=np.uint8))
        except (KeyError, TypeError, IndexError) as error:
            raise ValueError("a student observation is a dict with 'state' and 'occupancy' arrays "
                             f"(amtc/GoalReaching-v0's default form), got {type(observation).__name__}") from error
        single = state.ndim == 1
        if single:
            state, occupancy = state.unsqueeze(0), occupancy.unsqueeze(0)
        state_dim, channels = student_view(self.config)
        if state.shape[-1] != state_dim or occupancy.ndim != 4 or occupancy.shape[0] != state.shape[0]:
            raise ValueError(f"expected state (B, {state_dim}) and occupancy (B, {channels}, H, W), got "
                             f"{tuple(state.shape)} and {tuple(occupancy.shape)}")
        device = next(self.actor.parameters()).device
        batch = TensorDict({"state": state, "occupancy": occupancy}, batch_size=[state.shape[0]]).to(device)
        with torch.no_grad():
            action = self.actor(batch).get("action").to("cpu").numpy()
        return action[0] if single else action

    @property
    def held_out_success(self) -> float:
        """The success rate on the run's held-out goals recorded when the files were written."""
        return float(self.info["success"]["train"])


def available() -> list[str]:
    """The names of the shipped students."""
    return sorted(path.stem for path in STUDENTS_DIR.glob("*.pt") if path.with_suffix(".yaml").is_file())


def pretrained(name: str = "default", device: torch.device | str = "cpu", folder: str | Path | None = None
               ) -> PretrainedStudent:
    """The shipped student ``name`` (see :func:`available`), or one exported into ``folder``."""
    folder = STUDENTS_DIR if folder is None else Path(folder)
    weights, info_file = folder / f"{name}.pt", folder / f"{name}.yaml"
    if not (weights.is_file() and info_file.is_file()):
        names = available() if folder == STUDENTS_DIR else sorted(p.stem for p in folder.glob("*.pt"))
        raise UserError(f"no pretrained student {name!r} in {folder} (there: {', '.join(names) or 'none'})")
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
                   folder: str | Path = STUDENTS_DIR) -> Path:
    """Write ``NAME.pt`` and ``NAME.yaml`` from the run's newest checkpoint into ``folder``.

    The success rates recorded are measured here, on the run's own held-out and test sets, so that they
    are exactly what :func:`pretrained` then reaches. Returns the weights' path.
    """
    from amtc.experiment.builders import evaluate, make_eval_sets
    from amtc.experiment.cli import load_student
    from amtc.experiment.run_dir import RunDir

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_-]*", name):
        raise UserError(f"a student's name is letters, digits, '_' and '-' (e.g. a preset's name), got {name!r}")
    run = RunDir.open(run_dir, read_only=True)
    config = run.config
    torch.set_num_threads(config.threads)
    student, episode = load_student(run, torch.device("cpu"))
    results = evaluate(student.actor, make_eval_sets(config, test=True), config, torch.device("cpu"))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    torch.save(student.actor.state_dict(), buffer)
    info = {
        "name": name,
        "commit": commit,
        "command": command,
        "episode": episode,
        "success": {set_name: result.success_rate for set_name, result in results.items()},
        "final_distance": {set_name: round(result.final_distance, 4) for set_name, result in results.items()},
        "config": config_to_dict(config),
    }
    atomic_write_bytes(folder / f"{name}.pt", buffer.getvalue())
    atomic_write_bytes(folder / f"{name}.yaml", yaml.safe_dump(info, sort_keys=False).encode())
    logger.info("wrote %s: episode %d, success %s", folder / f"{name}.pt", episode, info["success"])
    return folder / f"{name}.pt"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m amtc.experiment.pretrained",
        description="Write a run's student (its newest checkpoint's actor) as a shipped pretrained student.",
    )
    parser.add_argument("run_dir", help="a finished run folder of python -m amtc.train")
    parser.add_argument("name", help="the student's name, e.g. default")
    parser.add_argument("--commit", required=True, help="the commit of the code that trained the run")
    parser.add_argument("--command", required=True, help="the command that trained the run")
    parser.add_argument("--folder", default=str(STUDENTS_DIR), help=f"where to write (default: {STUDENTS_DIR})")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        export_student(args.run_dir, args.name, commit=args.commit, command=args.command, folder=args.folder)
    except (UserError, ConfigError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
