"""amtc: Adversarial Multi-Teacher Curriculum Design with Traces.

Importing the package registers ``amtc/GoalReaching-v0`` with Gymnasium.
"""

import gymnasium

__version__ = "0.1.0"

gymnasium.register(id="amtc/GoalReaching-v0", entry_point="amtc.goal_env:GoalReachingEnv")
