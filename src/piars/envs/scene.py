"""What a locomotion scene provides to the environment, and the flat ground scene.

A scene builds its bodies in a freshly reset PyBullet world, may move them every physics step,
and answers the height of the walkable surface under a point (used for spawning, the
CoM-height termination and rewards). Terrain scenes live in `piars.envs.terrains`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import pybullet
import pybullet_data


@dataclass
class SpawnPose:
    """Where the robot starts: the ground point under the base (x, y, ground z) and heading."""

    position_world: np.ndarray
    yaw_rad: float = 0.0


@runtime_checkable
class Scene(Protocol):
    def build(self, client: int, rng: np.random.Generator) -> SpawnPose:
        """Create the bodies in a fresh world (the env has reset it) and return the spawn pose."""
        ...

    def update(self, client: int, time_s: float) -> None:
        """Called after every physics step (moving platforms); time since the episode start."""
        ...

    def ground_height_m(self, x_world: float, y_world: float) -> float:
        """Top surface height at (x, y) in metres; -inf over a gap."""
        ...


class FlatScene:
    """An infinite plane at z = 0 with friction 1.0 (Bullet multiplies it with the toes' 1.0)."""

    def __init__(self, friction: float = 1.0) -> None:
        self.friction = friction
        self.plane_id = -1

    def build(self, client: int, rng: np.random.Generator) -> SpawnPose:
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        self.plane_id = pybullet.loadURDF("plane_implicit.urdf", physicsClientId=client)
        pybullet.changeDynamics(self.plane_id, -1, lateralFriction=self.friction,
                                physicsClientId=client)
        return SpawnPose(position_world=np.zeros(3), yaw_rad=0.0)

    def update(self, client: int, time_s: float) -> None:
        pass

    def ground_height_m(self, x_world: float, y_world: float) -> float:
        return 0.0
