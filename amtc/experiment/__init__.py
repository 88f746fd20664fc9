"""A run: config and presets, builders, the training loop, evaluation, the run folder, the CLIs.

- :mod:`~amtc.experiment.config`: the typed config, presets and overrides;
- :mod:`~amtc.experiment.builders`: env, agents, policies, buffers and goal sets from a config;
- :mod:`~amtc.experiment.train`: the training loop;
- :mod:`~amtc.experiment.evaluation`: held-out goals and the noise-free evaluation;
- :mod:`~amtc.experiment.run_dir`, :mod:`~amtc.experiment.checkpoint`,
  :mod:`~amtc.experiment.train_state`, :mod:`~amtc.experiment.files`: what a run writes;
- :mod:`~amtc.experiment.cli`: ``python -m amtc.train`` and ``python -m amtc.evaluate``.
"""
