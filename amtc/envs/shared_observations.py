"""One observation space for every agent of the teacher-student game, for libraries that need it.

Teachers and the student observe different shapes (:mod:`amtc.envs.observations`). Many MARL
libraries (Tianshou's ``PettingZooEnv``, SuperSuit pipelines, parameter sharing) want one space for
all agents, so the game offers two more formats, built here from each agent's own observation:

- ``"shared"``: a ``Dict`` with ``occupancy`` uint8 (3, 75, 75), ``role`` float32
  (n_teachers + 1,) and ``state`` float32 (9,). A teacher's observation is padded to the
  student's shapes with exact zeros: ``state[7:9]`` (the goal) and ``occupancy[2]`` (the goal
  disc). ``role`` is one-hot at the agent's index in ``possible_agents``: ``role[i]`` for
  ``teacher_i``, ``role[n_teachers]`` for the student. The student's observation is unchanged
  apart from ``role``.
- ``"shared_flat"``: the same content as one float32 ``Box`` of ``3 * 75 * 75 + n_teachers + 1 + 9``
  values, in :func:`gymnasium.spaces.flatten` order (the ``Dict``'s keys sorted):
  ``occupancy`` (C order: channel, row, column), then ``role``, then ``state``.
  :func:`gymnasium.spaces.unflatten` with :func:`shared_space` gives the ``Dict`` back.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from amtc.envs.observations import CAR_SPEC
from amtc.envs.worlds import WorldSpec

PER_AGENT = "per_agent"
SHARED = "shared"
SHARED_FLAT = "shared_flat"
OBSERVATION_FORMATS = (PER_AGENT, SHARED, SHARED_FLAT)


def check_observation_format(value: object) -> str:
    if not isinstance(value, str) or value not in OBSERVATION_FORMATS:
        raise ValueError(f"observation_format must be one of {OBSERVATION_FORMATS}, got {value!r}")
    return value


def shared_space(n_teachers: int, spec: WorldSpec = CAR_SPEC) -> spaces.Dict:
    """The ``"shared"`` format's space: the student's space (of ``spec``'s world) plus the one-hot ``role``."""
    student = spec.student_space()
    return spaces.Dict(
        {
            "occupancy": student["occupancy"],
            "role": spaces.Box(0.0, 1.0, (n_teachers + 1,), dtype=np.float32),
            "state": student["state"],
        }
    )


def shared_flat_space(n_teachers: int, spec: WorldSpec = CAR_SPEC) -> spaces.Box:
    """The ``"shared_flat"`` format's space: :func:`shared_space` flattened, float32."""
    return spaces.flatten_space(shared_space(n_teachers, spec))


class SharedObservations:
    """Turns each agent's own observation into one of the shared formats.

    ``role`` is the agent's index in ``possible_agents`` (teachers ``0 .. n_teachers - 1``, the
    student ``n_teachers``); ``flat`` picks ``"shared_flat"`` over ``"shared"``.
    """

    def __init__(self, n_teachers: int, flat: bool, spec: WorldSpec = CAR_SPEC):
        self.n_teachers = n_teachers
        self.flat = flat
        self.spec = spec
        self._dict_space = shared_space(n_teachers, spec)
        self._state_size = self._dict_space["state"].shape[0]
        self._occupancy_shape = self._dict_space["occupancy"].shape

    def space(self) -> spaces.Space:
        """A new space object (each agent gets its own, all equal)."""
        return shared_flat_space(self.n_teachers, self.spec) if self.flat else shared_space(self.n_teachers, self.spec)

    def __call__(self, role: int, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray] | np.ndarray:
        state = np.zeros(self._state_size, np.float32)
        state[: observation["state"].shape[0]] = observation["state"]
        occupancy = np.zeros(self._occupancy_shape, np.uint8)
        occupancy[: observation["occupancy"].shape[0]] = observation["occupancy"]
        one_hot = np.zeros(self.n_teachers + 1, np.float32)
        one_hot[role] = 1.0
        shared = {"occupancy": occupancy, "role": one_hot, "state": state}
        if self.flat:
            return spaces.flatten(self._dict_space, shared)
        return shared


__all__ = [
    "OBSERVATION_FORMATS",
    "PER_AGENT",
    "SHARED",
    "SHARED_FLAT",
    "SharedObservations",
    "check_observation_format",
    "shared_flat_space",
    "shared_space",
]
