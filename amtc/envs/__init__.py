"""The worlds and the two envs built on them: NumPy, PyBullet (and MuJoCo for PointMaze), no torch.

- :mod:`~amtc.envs.worlds`: what the envs need of a world (:class:`~amtc.envs.worlds.World`,
  :class:`~amtc.envs.worlds.WorldSpec`), ``make_world``, and ``register_world`` for one's own;
- :mod:`~amtc.envs.point_maze`: Gymnasium-Robotics' PointMaze as a world (the ``maze`` extra);
- :mod:`~amtc.envs.world`: :class:`~amtc.envs.world.CarWorld`, the resettable arena (physics in
  :mod:`~amtc.envs.car`, obstacles in :mod:`~amtc.envs.layouts`, the occupancy map in
  :mod:`~amtc.envs.raster`, pictures in :mod:`~amtc.envs.rendering`);
- :mod:`~amtc.envs.teacher_student_v0`: the teacher-student game, a PettingZoo AEC env;
- :mod:`~amtc.envs.goal_reaching`: the student alone (``gymnasium.make("amtc/GoalReaching-v0")``);
- :mod:`~amtc.envs.rules`: what success is, and the game's phases;
- :mod:`~amtc.envs.reachability`: whether a goal can be driven to.
"""
