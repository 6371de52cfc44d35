"""The task interface: what a task provides to the locomotion environment (`Task`), the
ground-truth robot state it sees (`RobotState`), and the forward-walking task the courses build
on (`ForwardTask`). The paper's tasks and the registered factories are in
`piars.envs.paper_tasks`.

Tasks read ground truth (`RobotState`): rewards and success are the simulator's business, the
policy only sees the noisy observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import gymnasium
import numpy as np

from piars.errors import ConfigError

if TYPE_CHECKING:
    from piars.envs.scene import Scene


@dataclass
class RobotState:
    """Ground-truth state of the robot at one instant (arrays are copies, safe to keep)."""

    time_s: float
    base_position_world: np.ndarray  # (3,) m
    base_quaternion_xyzw: np.ndarray  # (4,)
    rpy_rad: np.ndarray  # (3,) roll, pitch, yaw (PyBullet's Euler convention, Rz Ry Rx)
    rot_world_from_base: np.ndarray  # (3, 3)
    base_velocity_world: np.ndarray  # (3,) m/s
    base_velocity_yaw: np.ndarray  # (3,) m/s in the yaw-aligned frame
    angular_velocity_world: np.ndarray  # (3,) rad/s
    angular_velocity_base: np.ndarray  # (3,) rad/s (what a gyroscope measures)
    joint_angles_rad: np.ndarray  # (12,) URDF joint angles, legs FR FL RR RL
    foot_positions_base: np.ndarray  # (4, 3) toe-sphere centres, base frame
    foot_positions_world: np.ndarray  # (4, 3)
    foot_contacts: np.ndarray  # (4,) bool
    ground_height_m: float  # scene surface height under the base (last finite value)

    @property
    def yaw_rad(self) -> float:
        return float(self.rpy_rad[2])


@runtime_checkable
class Task(Protocol):
    def reset(self, env_state: RobotState, scene: Scene, rng: np.random.Generator) -> None: ...

    def reward(self, prev: RobotState, now: RobotState, dt_s: float) -> float: ...

    def terminated(self, now: RobotState) -> str | None:
        """A task-specific reason to end the episode (e.g. "goal_reached"), or None."""
        ...

    def success(self, now: RobotState) -> bool: ...

    def extra_observation(self, now: RobotState) -> dict[str, np.ndarray]: ...

    def extra_observation_space(self) -> dict[str, gymnasium.spaces.Box]: ...


class ForwardTask:
    """Walk along world +x: per policy step, R = (clip(v_x, -v_max, v_max) - w |yaw|) * dt.

    v_x is the mean world-x velocity over the step (displacement / dt). v_max = 0.375 m/s is the
    reference's cap (1.5 mm per 4 ms); w = 0.1 per rad keeps the heading. Multiplying by dt
    makes the return read in metres, like the reference's summed clipped displacements.
    Success: the base has moved `success_distance_m` (2 m) along +x from its start.
    """

    def __init__(self, max_speed_mps: float = 0.375, yaw_weight: float = 0.1,
                 success_distance_m: float = 2.0) -> None:
        if not max_speed_mps > 0:
            raise ConfigError(f"ForwardTask.max_speed_mps must be > 0, got {max_speed_mps}")
        if not yaw_weight >= 0:
            raise ConfigError(f"ForwardTask.yaw_weight must be >= 0, got {yaw_weight}")
        self.max_speed_mps = max_speed_mps
        self.yaw_weight = yaw_weight
        self.success_distance_m = success_distance_m
        self._start_x = 0.0

    def reset(self, env_state: RobotState, scene: Scene, rng: np.random.Generator) -> None:
        self._start_x = float(env_state.base_position_world[0])

    def reward(self, prev: RobotState, now: RobotState, dt_s: float) -> float:
        vx = (now.base_position_world[0] - prev.base_position_world[0]) / dt_s
        vx = float(np.clip(vx, -self.max_speed_mps, self.max_speed_mps))
        return (vx - self.yaw_weight * abs(now.yaw_rad)) * dt_s

    def terminated(self, now: RobotState) -> str | None:
        return None

    def success(self, now: RobotState) -> bool:
        return float(now.base_position_world[0]) - self._start_x >= self.success_distance_m

    def extra_observation(self, now: RobotState) -> dict[str, np.ndarray]:
        return {}

    def extra_observation_space(self) -> dict[str, gymnasium.spaces.Box]:
        return {}
