"""The car: PyBullet's MIT racecar (``pybullet_data/racecar/racecar.urdf``) and its controller.

Physics only, no game logic. The car's origin is the middle of its rear axle; its footprint is
0.46 x 0.30 m and reaches from 0.06 m behind the origin to 0.40 m ahead of it. Throttle sets the
target angular velocity of the four wheels (velocity motors with a force limit), steer the target
angle of the two front steering hinges (position motors). The controller keeps no state of its own
between steps, so a PyBullet snapshot holds all of the car.

Measured with ``python -m benchmarks.learning.car_dynamics`` (1/30 s steps, empty arena): top speed
3.35 m/s at full throttle, 1.68 m/s at half throttle; turning radius (speed / yaw rate) at full
lock (0.6 rad) 0.76 m at half throttle, and about 2.4 m at full throttle, where the car
understeers and slides.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet_data

from amtc.envs.quiet_import import import_quietly
from amtc.envs.worlds import check_action_entries

p = import_quietly("pybullet")

WHEEL_JOINTS = (2, 3, 5, 7)
STEERING_JOINTS = (4, 6)
WHEEL_RADIUS = 0.05
MAX_WHEEL_SPEED = 66.0
"""Target wheel speed at full throttle (rad/s): 3.3 m/s on a 0.05 m wheel."""
MAX_WHEEL_FORCE = 10.0
MAX_STEER_FORCE = 50.0

FOOTPRINT_FRONT = 0.40
FOOTPRINT_REAR = 0.06
FOOTPRINT_HALF_WIDTH = 0.15

ACTION_LOW = np.array([0.0, -0.6], dtype=np.float32)
ACTION_HIGH = np.array([1.0, 0.6], dtype=np.float32)
ACTION_MEANING = "[throttle, steer]"


def check_action(action) -> np.ndarray:
    """The action as float32 [throttle, steer], clipped to the box.

    Finite values outside the box are clipped; NaN, inf, a shape other than (2,) or values that
    are not real numbers (strings, complex numbers, booleans) raise, as in every world
    (:func:`amtc.envs.worlds.check_world_action`).
    """
    return np.clip(check_action_entries(action, 2, ACTION_MEANING), ACTION_LOW, ACTION_HIGH).astype(np.float32)


class Car:
    """One racecar body in a PyBullet client."""

    def __init__(self, client: int):
        self.client = client
        self.body = p.loadURDF(
            "racecar/racecar.urdf",
            [0.0, 0.0, 0.05],
            physicsClientId=client,
        )
        self.rest_height = self._settle()

    def _settle(self) -> float:
        """Let the car come to rest on the floor once; its base height then is the spawn height."""
        self.apply(np.zeros(2, dtype=np.float32))
        for _ in range(120):
            p.stepSimulation(physicsClientId=self.client)
        (_, _, z), _ = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return float(z)

    def place(self, x: float, y: float, yaw: float) -> None:
        """Put the car at rest on the floor: pose set, every velocity and joint zeroed."""
        orientation = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        p.resetBasePositionAndOrientation(
            self.body, [x, y, self.rest_height], orientation, physicsClientId=self.client
        )
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        for joint in range(p.getNumJoints(self.body, physicsClientId=self.client)):
            p.resetJointState(self.body, joint, 0.0, 0.0, physicsClientId=self.client)
        self.apply(np.zeros(2, dtype=np.float32))

    def apply(self, action: np.ndarray) -> None:
        """Set the motor targets for a checked action; takes effect at the next physics step."""
        throttle, steer = float(action[0]), float(action[1])
        p.setJointMotorControlArray(
            self.body,
            WHEEL_JOINTS,
            p.VELOCITY_CONTROL,
            targetVelocities=[throttle * MAX_WHEEL_SPEED] * len(WHEEL_JOINTS),
            forces=[MAX_WHEEL_FORCE] * len(WHEEL_JOINTS),
            physicsClientId=self.client,
        )
        p.setJointMotorControlArray(
            self.body,
            STEERING_JOINTS,
            p.POSITION_CONTROL,
            targetPositions=[steer] * len(STEERING_JOINTS),
            forces=[MAX_STEER_FORCE] * len(STEERING_JOINTS),
            physicsClientId=self.client,
        )

    def pose(self) -> tuple[float, float, float, float, float, float, float]:
        """(x, y, roll, pitch, yaw, vx, vy) in the world frame."""
        position, orientation = p.getBasePositionAndOrientation(
            self.body, physicsClientId=self.client
        )
        velocity, _ = p.getBaseVelocity(self.body, physicsClientId=self.client)
        roll, pitch, yaw = p.getEulerFromQuaternion(orientation)
        return (position[0], position[1], roll, pitch, yaw, velocity[0], velocity[1])

    @staticmethod
    def footprint(x: float, y: float, yaw: float) -> np.ndarray:
        """Corners (4, 2) of the car's footprint rectangle in the world frame."""
        local = np.array(
            [
                [FOOTPRINT_FRONT, FOOTPRINT_HALF_WIDTH],
                [FOOTPRINT_FRONT, -FOOTPRINT_HALF_WIDTH],
                [-FOOTPRINT_REAR, -FOOTPRINT_HALF_WIDTH],
                [-FOOTPRINT_REAR, FOOTPRINT_HALF_WIDTH],
            ]
        )
        c, s = math.cos(yaw), math.sin(yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def load_data_path(client: int) -> None:
    """Let the client find the URDFs that ship with pybullet."""
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
