"""amtc: Adversarial Multi-Teacher Curriculum Design with Traces.

Importing the package registers ``amtc/GoalReaching-v0`` with Gymnasium. The layers, each
importing only those above it in this list:

- :mod:`amtc.envs`: the worlds (the car, PointMaze, one's own) and the two envs (no torch);
- :mod:`amtc.rollout`: the games as a batched TorchRL env, and the collection policy;
- :mod:`amtc.learning`: networks, TD3, the BC loss, trials and replay;
- :mod:`amtc.experiment`: config and presets, builders, the training loop, evaluation, the run
  folder and the command lines.

``from amtc import teacher_student_v0`` is the PettingZoo game, and ``amtc.pretrained("default")``
a trained student shipped with the package (:mod:`amtc.experiment.pretrained`); both are imported
on first use.
"""

import importlib

import gymnasium

__version__ = "0.1.0"

gymnasium.register(id="amtc/GoalReaching-v0", entry_point="amtc.envs.goal_reaching:GoalReachingEnv")


def __getattr__(name: str):
    if name == "teacher_student_v0":
        return importlib.import_module("amtc.envs.teacher_student_v0")
    if name == "pretrained":
        return importlib.import_module("amtc.experiment.pretrained").pretrained
    raise AttributeError(f"module 'amtc' has no attribute {name!r}")
