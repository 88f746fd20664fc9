"""Checkpoints: everything a run needs to continue exactly, written atomically."""

from __future__ import annotations

from pathlib import Path

import torch

from amtc.experiment.config import config_to_dict
from amtc.experiment.files import atomic_torch_save
from amtc.experiment.run_dir import RunDir
from amtc.experiment.train_state import TrainState
from amtc.learning.replay import buffer_state_dict
from amtc.learning.td3 import TD3Agent
from amtc.learning.trials import TrialAssembler
from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.policy import CurriculumPolicy

CHECKPOINT_FORMAT = 2
CHECKPOINTS_KEPT = 2


def save_checkpoint(run: RunDir, state: TrainState, agents: dict[str, TD3Agent], buffers: dict,
                    env: TeacherStudentBatchEnv, assembler: TrialAssembler, policy: CurriculumPolicy) -> Path:
    """Everything the run needs to continue exactly, written atomically; older ones pruned."""
    path = run.checkpoint_path(state.episodes)
    atomic_torch_save({
        "format": CHECKPOINT_FORMAT,
        "config": config_to_dict(run.config),
        "state": state.state_dict(),
        "agents": {group: agent.state_dict() for group, agent in agents.items()},
        "buffers": {group: buffer_state_dict(buffer) for group, buffer in buffers.items()},
        "env": env.state_dict(),
        "assembler": assembler.state_dict(),
        "exploration_memory": policy.memory_state_dict(),
        "torch_rng": torch.get_rng_state(),
    }, path)
    kept = sorted(run.checkpoints.glob("episode_*.pt"))
    for old in kept[:-CHECKPOINTS_KEPT]:
        old.unlink()
    return path


def load_checkpoint(run: RunDir) -> dict:
    """The newest checkpoint of a run; a clear error when there is none or it is unreadable."""
    latest = run.latest_checkpoint()
    if latest is None:
        raise FileNotFoundError(f"{run.checkpoints} holds no checkpoint to resume from")
    _, path = latest
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:
        raise ValueError(f"checkpoint {path} is corrupt or unreadable: {error}") from error
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"checkpoint {path} is not a format-{CHECKPOINT_FORMAT} amtc checkpoint")
    return checkpoint
