"""What learns: networks, TD3 agents, the behaviour-cloning loss, trials and replay.

- :mod:`~amtc.learning.networks`: the map-and-state actor and critics;
- :mod:`~amtc.learning.td3`: a TD3 agent (TorchRL's ``TD3Loss``, exploration, optimisers);
- :mod:`~amtc.learning.bc_loss`: :class:`~amtc.learning.bc_loss.BCLoss`, the student's BC term;
- :mod:`~amtc.learning.trials`: collected rows cut into per-agent transitions (teacher credit,
  trace relabelling);
- :mod:`~amtc.learning.replay`: replay buffers and their compact checkpoint form.
"""
