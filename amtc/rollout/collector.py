"""The TorchRL collector over the batched games."""

from __future__ import annotations

from torchrl.collectors import Collector

from amtc.rollout.batch_env import TeacherStudentBatchEnv
from amtc.rollout.policy import CurriculumPolicy


def make_collector(env: TeacherStudentBatchEnv, policy: CurriculumPolicy,
                   frames_per_batch: int) -> Collector:
    """A TorchRL collector over the batched games; ``frames_per_batch`` counts turns of all games.

    Each batch is the collector's own buffer, overwritten by the next one (``return_same_td``):
    this saves a copy of every batch (the maps make it tens of MB), and
    :class:`amtc.learning.trials.TrialAssembler` copies whatever it keeps. Clone a batch to hold on to it.
    """
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=-1,
        split_trajs=False,
        return_same_td=True,
        auto_register_policy_transforms=False,
    )
