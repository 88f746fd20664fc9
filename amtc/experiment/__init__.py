"""A run of the method: builders, the training loop, evaluation, checkpoints, the command lines
(the config and the run folder are :mod:`amtc.runs`'s).

- :mod:`~amtc.experiment.builders`: env, agents, policies, buffers and goal sets from a config;
- :mod:`~amtc.experiment.train`: the training loop;
- :mod:`~amtc.experiment.evaluation`: held-out goals and the noise-free evaluation;
- :mod:`~amtc.experiment.checkpoint`, :mod:`~amtc.experiment.train_state`: what a checkpoint holds;
- :mod:`~amtc.experiment.pretrained`: the shipped students and their exporter;
- :mod:`~amtc.experiment.cli`: ``python -m amtc.train`` and ``python -m amtc.evaluate``.
"""
