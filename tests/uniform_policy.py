"""The policy the collection tests drive games with: uniform random actions for every group."""

from amtc.envs.car import ACTION_HIGH, ACTION_LOW
from amtc.rollout.policy import CurriculumPolicy, UniformPolicy


def uniform_curriculum_policy(n_teachers: int) -> CurriculumPolicy:
    uniform = UniformPolicy(ACTION_LOW, ACTION_HIGH)
    policies = {f"teacher_{k}": uniform for k in range(n_teachers)} | {"student": uniform}
    return CurriculumPolicy(policies, n_teachers)
