"""The update benchmark's minimal PyTorch step is the same update as the trainer's, not a strawman."""

import pytest
import torch

from amtc.experiment.train import update
from amtc.learning.replay import BatchSampler
from amtc.runs.config import load_config
from benchmarks.speed.update_speed import MinimalTD3, fill_buffers

SMALL = ("td3.batch_size=32", "game.teacher_steps=12", "game.student_steps=16", "collector.num_envs=4")


@pytest.mark.parametrize("group", ["student", "teacher_0"])
def test_minimal_step_computes_the_trainers_losses(group):
    config = load_config("default", SMALL)
    buffers, agents = fill_buffers(config, episodes=2)
    agent = agents[group]
    trace = buffers["trace"] if group == "student" else None
    minimal = MinimalTD3(agent, buffers[group], trace)
    samplers = {name: BatchSampler(buffer) for name, buffer in buffers.items()}
    for step in range(4):
        torch.manual_seed(step)
        losses = update(agent, samplers[group], 1, samplers["trace"] if trace is not None else None)
        torch.manual_seed(step)
        critic_loss, actor_loss = minimal.update()
        assert critic_loss == pytest.approx(losses["loss_qvalue"], rel=1e-4, abs=1e-6)
        if actor_loss is not None:
            bc = losses.get("loss_bc", 0.0)
            assert actor_loss == pytest.approx(losses["loss_actor"] + bc, rel=1e-4, abs=1e-6)
