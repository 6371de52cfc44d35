"""The Unitree Laikago on a physics engine: loading, settling, state, sensors, motor commands.

The robot talks to the simulator through a `piars.envs.physics.world.PhysicsWorld` only, so the
same class runs on PyBullet and MuJoCo. Motor order is FR, FL, RR, RL x (abduction, hip,
knee). Everything in piars uses URDF joint angles. The Unitree SDK (the real robot) uses
sdk = (urdf - offset) * direction with directions (-1, 1, 1) for right legs and (1, 1, 1) for
left legs and offsets (0, -0.6, 0.66) per leg; `urdf_to_sdk` / `sdk_to_urdf` convert. The
standing pose is SDK (0, 0.67, -1.25), URDF (0, 0.07, -0.59): toes 0.456 m below the base,
knees pointing backwards.

The knee is "backwards" (an invalid configuration) when the URDF knee angle exceeds
`KNEE_STRAIGHT_URDF_RAD` (the angle at which thigh and shank are aligned): the leg has
straightened through its singularity and now bends forwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from piars.envs.physics.settings import PhysicsSettings
from piars.envs.physics.world import MotorCommand, PhysicsWorld
from piars.envs.robot import kinematics
from piars.envs.robot.motor import NUM_MOTORS, MotorParams

URDF_PATH = "laikago/laikago_toes_zup.urdf"
JOINT_DIRECTIONS = np.array([-1, 1, 1, 1, 1, 1, -1, 1, 1, 1, 1, 1], dtype=float)
JOINT_OFFSETS = np.array([0.0, -0.6, 0.66] * 4)
STANDING_SDK = np.array([0.0, 0.67, -1.25] * 4)
TOTAL_MASS_KG = 25.567
TOE_RADIUS_M = 0.03


def sdk_to_urdf(q_sdk: np.ndarray) -> np.ndarray:
    return np.asarray(q_sdk) * JOINT_DIRECTIONS + JOINT_OFFSETS


def urdf_to_sdk(q_urdf: np.ndarray) -> np.ndarray:
    return (np.asarray(q_urdf) - JOINT_OFFSETS) * JOINT_DIRECTIONS


STANDING_URDF = sdk_to_urdf(STANDING_SDK)


def _knee_straight_angle() -> float:
    # Knee angle at which the shank continues the thigh direction (both in the hip y-z plane).
    thigh = kinematics.KNEE_OFFSETS_HIP[0, 1:]
    shank = kinematics.TOE_OFFSET_HIP[1:]
    return float(np.arctan2(thigh[1], thigh[0]) - np.arctan2(shank[1], shank[0]))


KNEE_STRAIGHT_URDF_RAD = _knee_straight_angle()


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the Gaussian noise the sensor layer adds (0 turns a sensor clean)."""

    rpy_rad: float = 0.005
    gyro_radps: float = 0.02
    accelerometer_mps2: float = 0.1
    joint_angle_rad: float = 0.001
    joint_velocity_radps: float = 0.05

    def scaled(self, factor: float) -> SensorNoise:
        return SensorNoise(*(factor * v for v in (self.rpy_rad, self.gyro_radps,
                                                   self.accelerometer_mps2, self.joint_angle_rad,
                                                   self.joint_velocity_radps)))


@dataclass
class SensorReadings:
    """What the controller and the policy may see: noisy IMU and encoders, binary contacts."""

    rpy_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rot_world_from_base: np.ndarray = field(default_factory=lambda: np.eye(3))
    gyro_base_radps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accelerometer_base_mps2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    joint_angles_rad: np.ndarray = field(default_factory=lambda: np.zeros(NUM_MOTORS))
    joint_velocities_radps: np.ndarray = field(default_factory=lambda: np.zeros(NUM_MOTORS))
    foot_contacts: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool))


@numba.njit(cache=True, nogil=True)
def _rotation_from_rpy(roll: float, pitch: float, yaw: float, out: np.ndarray) -> None:
    """R = Rz(yaw) Ry(pitch) Rx(roll) into out (3, 3): `kinematics._rpy_matrix`, compiled."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    out[0, 0] = cy * cp
    out[0, 1] = cy * sp * sr - sy * cr
    out[0, 2] = cy * sp * cr + sy * sr
    out[1, 0] = sy * cp
    out[1, 1] = sy * sp * sr + cy * cr
    out[1, 2] = sy * sp * cr - cy * sr
    out[2, 0] = -sp
    out[2, 1] = cp * sr
    out[2, 2] = cp * cr


@numba.njit(cache=True, nogil=True)
def _rpy_xyzw(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    sin_pitch = -2.0 * (x * z - w * y)
    if sin_pitch >= 1.0:
        pitch = math.pi / 2.0
    elif sin_pitch <= -1.0:
        pitch = -math.pi / 2.0
    else:
        pitch = math.asin(sin_pitch)
    roll = math.atan2(2.0 * (y * z + w * x), w * w - x * x - y * y + z * z)
    yaw = math.atan2(2.0 * (x * y + w * z), w * w + x * x - y * y - z * z)
    return roll, pitch, yaw


def rpy_from_quaternion(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll), PyBullet's getEulerFromQuaternion)."""
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    return np.array(_rpy_xyzw(x, y, z, w))


@numba.njit(cache=True, nogil=True)
def _sense(quaternion_xyzw, rot_world_from_base, angular_velocity_world, velocity_world,
           previous_velocity_world, acceleration_world, gravity_mps2, elapsed_s, noise,
           joint_angles, joint_velocities, foot_contacts, rpy_out, rot_out, gyro_out,
           accelerometer_out, joint_angles_out, joint_velocities_out, foot_contacts_out) -> None:
    """`Laikago.sense`'s arithmetic, given the scaled noise (33,) in the order rpy, gyro,
    accelerometer, joint angles, joint velocities."""
    for i in range(3):
        acceleration_world[i] = (velocity_world[i] - previous_velocity_world[i]) / elapsed_s
        previous_velocity_world[i] = velocity_world[i]
    q = quaternion_xyzw
    roll, pitch, yaw = _rpy_xyzw(q[0], q[1], q[2], q[3])
    rpy_out[0] = roll + noise[0]
    rpy_out[1] = pitch + noise[1]
    rpy_out[2] = yaw + noise[2]
    _rotation_from_rpy(rpy_out[0], rpy_out[1], rpy_out[2], rot_out)
    rot = rot_world_from_base
    w = angular_velocity_world
    a0, a1 = acceleration_world[0], acceleration_world[1]
    a2 = acceleration_world[2] + gravity_mps2  # specific force, world frame
    for i in range(3):  # R^T w and R^T f, then the noise
        gyro_out[i] = rot[0, i] * w[0] + rot[1, i] * w[1] + rot[2, i] * w[2] + noise[3 + i]
        accelerometer_out[i] = rot[0, i] * a0 + rot[1, i] * a1 + rot[2, i] * a2 + noise[6 + i]
    for i in range(joint_angles.shape[0]):
        joint_angles_out[i] = joint_angles[i] + noise[9 + i]
        joint_velocities_out[i] = joint_velocities[i] + noise[21 + i]
    for leg in range(4):
        foot_contacts_out[leg] = foot_contacts[leg]


def rotation_from_quaternion(quaternion_xyzw: np.ndarray, out: np.ndarray | None = None
                             ) -> np.ndarray:
    """The 3x3 rotation world-from-body of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    out = np.empty((3, 3)) if out is None else out
    _rotation_from_quaternion(x, y, z, w, out)
    return out


@numba.njit(cache=True, nogil=True)
def _rotation_from_quaternion(x: float, y: float, z: float, w: float, out: np.ndarray) -> None:
    out[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[0, 1] = 2.0 * (x * y - z * w)
    out[0, 2] = 2.0 * (x * z + y * w)
    out[1, 0] = 2.0 * (x * y + z * w)
    out[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[1, 2] = 2.0 * (y * z - x * w)
    out[2, 0] = 2.0 * (x * z - y * w)
    out[2, 1] = 2.0 * (y * z + x * w)
    out[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@numba.njit(cache=True, nogil=True)
def _state_is_finite(position, velocity, joint_angles, joint_velocities) -> bool:
    """All finite, base speed components under 50 m/s, joint rates under 500 rad/s."""
    for array in (position, velocity, joint_angles, joint_velocities):
        for value in array:
            if not math.isfinite(value):
                return False
    for value in velocity:
        if not abs(value) < 50.0:
            return False
    for value in joint_velocities:
        if not abs(value) < 500.0:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _knee_backwards(joint_angles, knee_straight_rad) -> bool:
    for knee in range(2, joint_angles.shape[0], 3):
        if joint_angles[knee] > knee_straight_rad:
            return True
    return False


SETTLE_KP = 220.0
SETTLE_KD = 2.0


class Laikago:
    """One simulated Laikago in a physics world; torque-controlled through hybrid commands."""

    def __init__(
        self,
        world: PhysicsWorld,
        physics: PhysicsSettings,
        motor: MotorParams,
        sensor_noise: SensorNoise,
    ) -> None:
        self.world = world
        self.physics = physics
        self.motor_params = motor
        self.motor_strength = np.ones(NUM_MOTORS)
        self.motor_gain_scale = 1.0
        self.sensor_noise = sensor_noise
        # Ground-truth state, refreshed by read_state().
        self.base_position_world = np.zeros(3)
        self.base_quaternion_xyzw = np.array([0.0, 0.0, 0.0, 1.0])
        self.rot_world_from_base = np.eye(3)
        self.base_velocity_world = np.zeros(3)
        self.base_angular_velocity_world = np.zeros(3)
        self.joint_angles = np.zeros(NUM_MOTORS)
        self.joint_velocities = np.zeros(NUM_MOTORS)
        self.foot_contacts = np.zeros(4, dtype=bool)
        self.foot_normal_forces_n = np.zeros(4)
        self.body_contact = False
        self._applied_torques = np.zeros(NUM_MOTORS)
        self._previous_velocity_world = np.zeros(3)
        self.base_acceleration_world = np.zeros(3)
        self._noise_std: np.ndarray | None = None
        self._noise_source: SensorNoise | None = None

    # ---------------------------------------------------------------- loading
    def load(self, position_world: np.ndarray, yaw_rad: float) -> None:
        """Put the robot standing above position_world (the ground point under the robot)."""
        self.world.add_robot(self.standing_base_position(position_world), yaw_rad, STANDING_URDF,
                             self.physics.foot_friction)

    @staticmethod
    def standing_base_position(ground_point_world: np.ndarray) -> np.ndarray:
        # Toes 1 cm above the ground, so the robot settles onto it instead of starting inside it.
        toe_depth = -kinematics.foot_positions_base(STANDING_URDF)[:, 2].mean()
        return np.asarray(ground_point_world, dtype=float) + np.array(
            [0.0, 0.0, toe_depth + TOE_RADIUS_M + 0.01])

    def set_foot_friction(self, friction: float) -> None:
        self.world.set_foot_friction(friction)

    def set_mass_scale(self, base_mass_scale: float, leg_mass_scale: float,
                       inertia_scale: float) -> None:
        self.world.set_mass_scale(base_mass_scale, leg_mass_scale, inertia_scale)

    def set_motor_model(self, strength: np.ndarray | None = None, gain_scale: float = 1.0) -> None:
        """The randomised motor strength (per motor) and PD gain scale; resets the latency."""
        if strength is not None:
            self.motor_strength = np.asarray(strength, dtype=float).copy()
        self.motor_gain_scale = float(gain_scale)
        self.world.set_motor_model(self.motor_params.torque_limit_nm, self.motor_strength,
                                   self.motor_gain_scale, self.motor_params.latency_s)

    def settle(self, duration_s: float = 0.5) -> None:
        """Hold the standing pose with joint PD while the robot drops onto the ground."""
        steps = int(round(duration_s / self.world.time_step_s))
        zeros = np.zeros(NUM_MOTORS)
        self.set_motor_model(gain_scale=self.motor_gain_scale)
        hold = MotorCommand(STANDING_URDF.copy(), zeros, np.full(NUM_MOTORS, SETTLE_KP),
                            np.full(NUM_MOTORS, SETTLE_KD), zeros)
        self.world.set_motor_command(hold)
        if steps:
            self.world.advance(steps, move_platforms=False)
        self.set_motor_model(gain_scale=self.motor_gain_scale)
        self.read_state()
        self.reset_velocity_history()

    # ------------------------------------------------------------- per step
    def read_state(self) -> None:
        """Refresh the ground-truth state: base, joints, contacts."""
        world = self.world
        world.read_base(self.base_position_world, self.base_quaternion_xyzw,
                        self.base_velocity_world, self.base_angular_velocity_world)
        q = self.base_quaternion_xyzw
        _rotation_from_quaternion(q[0], q[1], q[2], q[3], self.rot_world_from_base)
        world.read_joints(self.joint_angles, self.joint_velocities)
        self.body_contact = world.read_contacts(self.foot_contacts, self.foot_normal_forces_n)

    @property
    def applied_torques(self) -> np.ndarray:
        """The joint torques of the last physics step (N m)."""
        self.world.applied_torques(self._applied_torques)
        return self._applied_torques

    def reset_velocity_history(self) -> None:
        self._previous_velocity_world[:] = self.base_velocity_world
        self.base_acceleration_world[:] = 0.0

    def state_is_finite(self) -> bool:
        return bool(_state_is_finite(self.base_position_world, self.base_velocity_world,
                                     self.joint_angles, self.joint_velocities))

    def invalid_joints(self) -> bool:
        return bool(_knee_backwards(self.joint_angles, KNEE_STRAIGHT_URDF_RAD))

    def rpy(self) -> np.ndarray:
        return rpy_from_quaternion(self.base_quaternion_xyzw)

    def sense(self, rng: np.random.Generator, out: SensorReadings,
              elapsed_s: float) -> SensorReadings:
        """Noisy sensor readings from the ground truth of the last read_state().

        The accelerometer reports the mean acceleration since the previous call, elapsed_s ago
        (a finite difference of the base velocity), as specific force in the base frame.
        """
        n = self.sensor_noise
        if self._noise_std is None or self._noise_source is not n:
            self._noise_source = n
            self._noise_std = np.concatenate((
                np.full(3, n.rpy_rad), np.full(3, n.gyro_radps), np.full(3, n.accelerometer_mps2),
                np.full(NUM_MOTORS, n.joint_angle_rad),
                np.full(NUM_MOTORS, n.joint_velocity_radps)))
        noise = rng.standard_normal(self._noise_std.shape[0])  # one draw per step: cheaper
        noise *= self._noise_std
        _sense(self.base_quaternion_xyzw, self.rot_world_from_base,
               self.base_angular_velocity_world, self.base_velocity_world,
               self._previous_velocity_world, self.base_acceleration_world,
               float(self.physics.gravity_mps2), float(elapsed_s), noise, self.joint_angles,
               self.joint_velocities, self.foot_contacts, out.rpy_rad, out.rot_world_from_base,
               out.gyro_base_radps, out.accelerometer_base_mps2, out.joint_angles_rad,
               out.joint_velocities_radps, out.foot_contacts)
        return out
