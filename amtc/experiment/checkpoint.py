"""Checkpoints: everything a run needs to continue exactly, written atomically and checksummed.

Each ``episode_N.pt`` has its SHA-256 in ``episode_N.pt.sha256`` (``sha256sum -c`` reads it),
written before the checkpoint appears. Loading verifies it before anything is unpickled, so a
damaged file (flipped bits, a torn copy) never reaches torch or PyBullet: the newest intact
checkpoint is used instead, with a warning naming the bad one.

A checkpoint also keeps the metrics rows written up to it, so that a resumed run's
``metrics.csv`` always reaches its checkpoint: rows the file has lost are written back.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from amtc.experiment.train_state import TrainState
from amtc.learning.replay import buffer_state_dict
from amtc.learning.td3 import TD3Agent
from amtc.learning.trials import TrialAssembler
from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.policy import CurriculumPolicy
from amtc.runs.config import config_from_dict, config_to_dict
from amtc.runs.files import UserError, atomic_torch_save_checksummed, checksum_path, verify_checksum
from amtc.runs.run_dir import RunDir, prune_checkpoint_folder
from amtc.runs.sections import Config, ConfigError
from amtc.runs.trial_log import TrialLog

logger = logging.getLogger(__name__)

CHECKPOINT_FORMAT = 3
"""3: checksummed, and records whether the run finished (and, since it was added, the metrics
rows and the trial log's unfinished episodes; a checkpoint without them loads as before)."""
CHECKPOINTS_KEPT = 2
SET_ASIDE_SUFFIX = ".corrupt"


class CheckpointError(UserError, ValueError):
    """No checkpoint of the run can be used (damaged, of another format, or of another config)."""


class NoCheckpointError(UserError, FileNotFoundError):
    """The run has no checkpoint at all."""


@dataclass
class LoadedCheckpoint:
    """A verified checkpoint: its episode, file and content, and the newer files that were not."""

    episode: int
    path: Path
    data: dict
    rejected: list[Path] = field(default_factory=list)

    @property
    def finished(self) -> bool:
        """Whether the run had reached its end when this checkpoint was written."""
        return bool(self.data["finished"])


def save_checkpoint(run: RunDir, state: TrainState, agents: dict[str, TD3Agent], buffers: dict,
                    env: TeacherStudentBatchEnv, assembler: TrialAssembler, policy: CurriculumPolicy,
                    trial_log: TrialLog, finished: bool) -> Path:
    """Everything the run needs to continue exactly, written atomically; older ones pruned."""
    path = run.checkpoint_path(state.episodes)
    atomic_torch_save_checksummed({
        "format": CHECKPOINT_FORMAT,
        "config": config_to_dict(run.config),
        "finished": finished,
        "state": state.state_dict(),
        "agents": {group: agent.state_dict() for group, agent in agents.items()},
        "buffers": {group: buffer_state_dict(buffer) for group, buffer in buffers.items()},
        "env": env.state_dict(),
        "assembler": assembler.state_dict(),
        "trial_log": trial_log.state_dict(),
        "exploration_memory": policy.memory_state_dict(),
        "torch_rng": torch.get_rng_state(),
        "metrics": run.metrics.saved(),
    }, path)
    prune_checkpoints(run)
    return path


def prune_checkpoints(run: RunDir, kept: int = CHECKPOINTS_KEPT) -> None:
    """Delete all but the ``kept`` newest checkpoints, newest by episode number."""
    prune_checkpoint_folder(run.checkpoints, kept)


def _read(path: Path, map_location: Any) -> dict:
    verify_checksum(path)
    try:
        data = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as error:
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable: {error}") from error
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a format-{CHECKPOINT_FORMAT} amtc checkpoint")
    return data


def load_checkpoint(run: RunDir, map_location: Any = "cpu") -> LoadedCheckpoint:
    """The newest intact checkpoint of a run; reads only (evaluation may use it on a read-only copy).

    A checkpoint that fails its checksum or does not load is skipped with a warning naming it,
    and the one before it is tried. Raises :class:`NoCheckpointError` when there is none and
    :class:`CheckpointError` when none is intact.

    A run opened for writing (a resume) gets back, in its ``metrics.csv``, the rows the
    checkpoint holds and the file lacks, with a warning naming their episodes: otherwise they
    would never be written again, and the run would look finished short of its budget.
    """
    files = run.checkpoint_files()
    if not files:
        raise NoCheckpointError(
            f"{run.checkpoints} holds no checkpoint: the run ended before its first one; start it "
            f"again with: python -m amtc.train --config {run.config_path} --out {run.path}"
        )
    rejected: list[Path] = []
    reasons: list[str] = []
    for episode, path in reversed(files):
        try:
            data = _read(path, map_location)
        except UserError as error:
            logger.warning("skipping checkpoint %s: %s", path, error)
            rejected.append(path)
            reasons.append(str(error))
            continue
        if rejected:
            logger.warning("using the newest intact checkpoint, %s", path)
        loaded = LoadedCheckpoint(episode, path, data, rejected)
        if run.metrics is not None:
            restore_metrics(run, loaded)
        return loaded
    raise CheckpointError(f"no intact checkpoint in {run.checkpoints}: " + "; ".join(reasons))


def load_student(run: RunDir, device: Any = "cpu") -> tuple[TD3Agent, LoadedCheckpoint]:
    """The student agent of the run's newest intact checkpoint, and that checkpoint (read once: a
    real run's holds its replay buffers), for evaluation and export."""
    from amtc.experiment.builders import make_agents
    from amtc.rollout.rows import STUDENT_GROUP

    checkpoint = load_checkpoint(run, map_location=device)
    student = make_agents(run.config, torch.device(device))[STUDENT_GROUP]
    try:
        student.load_state_dict(checkpoint.data["agents"][STUDENT_GROUP])
    except (KeyError, RuntimeError) as error:
        raise UserError(f"checkpoint {checkpoint.path} does not fit the run's config.yaml: {error}") from error
    return student, checkpoint


def restore_metrics(run: RunDir, checkpoint: LoadedCheckpoint) -> None:
    """Write back the metrics rows ``checkpoint`` holds that ``run``'s metrics.csv lacks."""
    saved = checkpoint.data.get("metrics")
    if saved is None:
        return
    lost = run.metrics.restore(saved)
    if lost:
        logger.warning("%s lacked the rows of episode(s) %s: written back from checkpoint %s",
                       run.metrics_path, ", ".join(map(str, lost)), checkpoint.path.name)


def set_aside(paths: Sequence[Path]) -> None:
    """Rename damaged checkpoints (and their checksums) to ``*.corrupt``: kept for a look, but
    never loaded or counted among the kept checkpoints again."""
    for path in paths:
        for file in (path, checksum_path(path)):
            if file.exists():
                file.replace(file.with_name(file.name + SET_ASIDE_SUFFIX))
        logger.warning("set aside the damaged checkpoint as %s%s", path, SET_ASIDE_SUFFIX)


_ABSENT = object()


def config_differences(first: Mapping[str, Any], second: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested config dicts (or are in one only)."""
    keys = list(first) + [key for key in second if key not in first]
    differences = []
    for key in keys:
        a, b = first.get(key, _ABSENT), second.get(key, _ABSENT)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            differences += config_differences(a, b, f"{prefix}{key}.")
        elif a != b:
            differences.append(f"{prefix}{key}")
    return differences


def _value(data: Mapping[str, Any], dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(data, Mapping) or part not in data:
            return "(absent)"
        data = data[part]
    return data


def _with_defaults(data: Mapping[str, Any]) -> Mapping[str, Any]:
    """A saved config with the keys it lacks at their defaults; as saved if it is no valid config."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return config_to_dict(config_from_dict(data))
    except ConfigError:
        return data


def check_same_config(config: Config, checkpoint: LoadedCheckpoint, allowed: Sequence[str] = ()) -> None:
    """Raise :class:`CheckpointError` naming the keys where ``config`` differs from the config the
    checkpoint was written with (keys in ``allowed`` may differ). A key the checkpoint lacks (it
    came after the checkpoint's amtc) counts at its default, as it does in the run's config.yaml."""
    saved = _with_defaults(checkpoint.data["config"])
    differences = [key for key in config_differences(saved, config_to_dict(config)) if key not in allowed]
    if differences:
        listed = ", ".join(
            f"{key} ({_value(saved, key)!r} in the checkpoint, {_value(config_to_dict(config), key)!r} now)"
            for key in differences
        )
        raise CheckpointError(
            f"the config differs from the one checkpoint {checkpoint.path.name} was written with: "
            f"{listed}. A run continues with the config it started with: undo the change, or start "
            f"a new run with --out"
        )
