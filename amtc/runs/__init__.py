"""The run machinery: what a run is defined by and writes, apart from the method it runs.

- :mod:`~amtc.runs.sections`: the config's typed sections (every default, type and range);
- :mod:`~amtc.runs.config`: presets, overrides and run configs read and written;
- :mod:`~amtc.runs.run_dir`: the run folder, its lock and its tables (``metrics.csv``, ``trials.csv``);
- :mod:`~amtc.runs.trial_log`: the per-trial rows of ``trials.csv``;
- :mod:`~amtc.runs.files`: atomic, checksummed writes and the user errors they raise.

Below :mod:`amtc.experiment`, which builds the learners from a config and runs them; above
:mod:`amtc.learning`, whose trial records the trial log writes.
"""
