"""The TorchRL side of the games: many games as one batched env, and the policy that collects them.

- :mod:`~amtc.rollout.rows`: the row format (keys, spec, stacking), defined once;
- :mod:`~amtc.rollout.shards`: the games, in this process or in worker processes;
- :mod:`~amtc.rollout.batch_env`: :class:`~amtc.rollout.batch_env.TeacherStudentBatchEnv`;
- :mod:`~amtc.rollout.policy`: the per-turn routing of actions to the acting agent;
- :mod:`~amtc.rollout.collector`: the TorchRL collector.
"""
