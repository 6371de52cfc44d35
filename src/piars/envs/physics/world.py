"""The physics layer: one interface in front of PyBullet and MuJoCo.

Everything above it (the robot wrapper, the controller, the cameras, the scenes, the tasks and
the environment) talks to a :class:`PhysicsWorld` only, the way dm_control separates Physics
from Task. A world holds one terrain and one Laikago; an episode is::

    world.reset()                       # an empty world with the physics settings
    world.add_ground_plane(...) or world.add_terrain(layout)
    world.add_robot(position, yaw, ...)
    world.finalize()                    # MuJoCo compiles here; PyBullet has nothing to do
    ... read_* / set_motor_command / advance ...

The motor command is the hybrid PD + feed-forward command of `piars.envs.robot.motor`; a world
holds it over ``advance(n)`` physics steps, with the swing targets moving along their target
velocity: PyBullet runs the Python motor model every step, MuJoCo runs the same law in its
actuators and advances all n steps in one call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from piars.envs.terrains.layout import TerrainLayout


@dataclass(frozen=True)
class DepthView:
    """A pinhole depth camera in the world: pose, fields of view, clip range, resolution."""

    eye_world: np.ndarray  # (3,)
    forward_world: np.ndarray  # (3,) unit optical axis
    up_world: np.ndarray  # (3,) unit image-up direction, orthogonal to forward
    horizontal_fov_deg: float
    vertical_fov_deg: float
    near_m: float
    far_m: float  # pixels that see nothing closer read far_m
    width_px: int
    height_px: int
    # False: the robot's own parts are left out where an engine can skip them cheaply (MuJoCo's
    # ray casting); for a camera that cannot see the robot this changes no pixel.
    sees_robot: bool = True


@dataclass
class MotorCommand:
    """The hybrid command for the 12 motors (URDF joint order), held between control updates.

    The motor law per motor (`piars.envs.robot.motor`):
        tau = strength * clip(-g (kp (q - q_des(t)) + kd (qd - qd_des)) + tau_ff, +-limit)
    with q_des(t) = q_des + qd_des * t, t the time since the command was set, and g the gain
    scale of the dynamics randomisation.
    """

    q_des: np.ndarray
    qd_des: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau_ff: np.ndarray


@runtime_checkable
class PhysicsWorld(Protocol):
    engine: str
    time_step_s: float

    # ------------------------------------------------------------- building
    def reset(self, keep_robot: bool = False) -> None:
        """Empties the world (a fresh episode); ``keep_robot`` may keep the robot's body for the
        next ``add_robot`` where the engine gains from it (PyBullet)."""
        ...

    def add_ground_plane(self, friction: float) -> None: ...

    def add_terrain(self, layout: TerrainLayout) -> None:
        """Floor, static boxes and moving boxes (each following its motion from t = 0)."""
        ...

    def add_robot(self, base_position_world: np.ndarray, yaw_rad: float, standing_q: np.ndarray,
                  foot_friction: float) -> None: ...

    def finalize(self) -> None:
        """Called once the terrain and the robot are in."""
        ...

    def platform_positions(self) -> np.ndarray:
        """(N, 3) centres of the moving boxes, in layout order."""
        ...

    # ------------------------------------------------------- robot dynamics
    def set_mass_scale(self, base_mass_scale: float, leg_mass_scale: float,
                       inertia_scale: float) -> None: ...

    def set_foot_friction(self, friction: float) -> None: ...

    def set_motor_model(self, torque_limit_nm: float, strength: np.ndarray, gain_scale: float,
                        latency_s: float) -> None: ...

    # ---------------------------------------------------------------- state
    def read_base(self, position_world: np.ndarray, quaternion_xyzw: np.ndarray,
                  velocity_world: np.ndarray, angular_velocity_world: np.ndarray) -> None: ...

    def read_joints(self, angles: np.ndarray, velocities: np.ndarray) -> None: ...

    def read_contacts(self, foot_contacts: np.ndarray, foot_normal_forces_n: np.ndarray
                      ) -> bool:
        """Fills the per-foot contacts; returns True when another robot part touches the world."""
        ...

    def applied_torques(self, out: np.ndarray) -> None: ...

    def toe_positions_world(self) -> np.ndarray:
        """(4, 3) toe-sphere centres (tests and videos)."""
        ...

    # ------------------------------------------------------------ stepping
    def set_motor_command(self, command: MotorCommand) -> bool:
        """Holds a new command from now on; False (nothing sent) if it is not finite."""
        ...

    def advance(self, steps: int, move_platforms: bool = True) -> int:
        """Advances up to ``steps`` physics steps with the held command; returns the steps done
        (fewer when a torque or the state stops being finite). ``move_platforms`` False: the
        platforms hold their pose and the world's clock stands (settling before an episode)."""
        ...

    def set_base_external_force(self, force_base_n: np.ndarray | None) -> None:
        """A force on the base's origin, in the base frame, held until changed (tests)."""
        ...

    # -------------------------------------------------------------- sensors
    def depth_image(self, view: DepthView) -> np.ndarray:
        """Planar depth along the optical axis (height_px, width_px) float32 metres."""
        ...

    def render_rgb(self, eye_world: np.ndarray, target_world: np.ndarray,
                   up_world: np.ndarray, fov_deg: float, width_px: int, height_px: int
                   ) -> np.ndarray:
        """An RGB picture (height_px, width_px, 3) uint8 for videos."""
        ...

    def robot_pixel_mask(self, eye_world: np.ndarray, target_world: np.ndarray,
                         up_world: np.ndarray, fov_deg: float, width_px: int, height_px: int
                         ) -> np.ndarray:
        """Which pixels of the same picture show the robot, (height_px, width_px) bool (tests
        that the video camera keeps the robot in sight)."""
        ...

    def close(self) -> None: ...
