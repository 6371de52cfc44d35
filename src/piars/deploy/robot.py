"""The robot side of a deployed policy: what a robot gives the policy and what it takes back.

A `Robot` reads its sensors into a `SensorReading` (two raw depth frames, the raw proprioceptive
vector, the navigation goal where there is one) and accepts a command (the policy's output, the
20-d high-level command normalised to [-1, 1]; see `piars.envs.control.controller` and
docs/DEPLOYMENT.md for units and frames). `piars.deploy.loop.ControlLoop` drives one at the policy
rate. Implementations: `SimRobot` (a piars simulator), `ReplayRobot` (a recorded log); a real
robot implements the same three methods over its own drivers.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass
class SensorReading:
    """One time step of sensor data, as the robot measured it (nothing pre-processed).

    depth_front_m, depth_rear_m: (H, W) float32 planar depth in metres along the optical axis,
    0 or NaN where the camera has no measurement (any H >= 24, W >= 32; 640x480 on the robot).
    proprio: (48,) float32 in the layout of `piars.envs.locomotion_env` (CoM height, roll, pitch,
    CoM velocity, gyro rates, feet in the base frame, contacts, gait phases, previous command).
    goal: (2,) float32 goal in the yaw-aligned frame (x ahead, y left), metres; None off navigation.
    time_s: the robot's clock when the reading was taken.
    """

    depth_front_m: np.ndarray
    depth_rear_m: np.ndarray
    proprio: np.ndarray
    time_s: float = 0.0
    goal: np.ndarray | None = None


class Robot(ABC):
    """Sensors in, commands out. ``policy_dt_s`` is the rate the policy was trained at."""

    policy_dt_s: float = 0.05

    def reset(self) -> SensorReading:
        """Bring the robot to its start (a no-op on hardware) and read the first sensors."""
        return self.read_sensors()

    @abstractmethod
    def read_sensors(self) -> SensorReading:
        """The latest sensor data."""

    @abstractmethod
    def send_command(self, command: np.ndarray) -> None:
        """Hand the low-level controller a new high-level command (20,) in [-1, 1]."""

    def stop_reason(self) -> str | None:
        """Why the loop must stop now (fell, log exhausted, operator stop), or None."""
        return None

    def close(self) -> None:  # noqa: B027  (optional hook: most robots have nothing to free)
        """Release drivers and files."""

    def __enter__(self) -> Robot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
