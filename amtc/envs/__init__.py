"""The car world and the two envs built on it: NumPy and PyBullet only, no torch.

- :mod:`~amtc.envs.world`: :class:`~amtc.envs.world.CarWorld`, the resettable arena (physics in
  :mod:`~amtc.envs.car`, obstacles in :mod:`~amtc.envs.layouts`, the occupancy map in
  :mod:`~amtc.envs.raster`, pictures in :mod:`~amtc.envs.rendering`);
- :mod:`~amtc.envs.teacher_student_v0`: the teacher-student game, a PettingZoo AEC env;
- :mod:`~amtc.envs.goal_reaching`: the student alone (``gymnasium.make("amtc/GoalReaching-v0")``);
- :mod:`~amtc.envs.rules`: what success is, and the game's phases;
- :mod:`~amtc.envs.reachability`: whether a goal can be driven to.
"""
