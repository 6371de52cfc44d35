"""The Unitree Laikago in PyBullet: loading, joint map, settling, state queries, torques.

Joint map (PyBullet joint ids of `laikago_toes_zup.urdf`, checked with getJointInfo):
    leg  abduction  hip  knee  toe link
    FR   0          1    2     3
    FL   4          5    6     7
    RR   8          9    10    11
    RL   12         13   14    15
Motor order is FR, FL, RR, RL x (abduction, hip, knee). Everything in piars uses URDF joint
angles. The Unitree SDK (the real robot) uses sdk = (urdf - offset) * direction with
directions (-1, 1, 1) for right legs and (1, 1, 1) for left legs and offsets (0, -0.6, 0.66)
per leg; `urdf_to_sdk` / `sdk_to_urdf` convert. The standing pose is SDK (0, 0.67, -1.25),
URDF (0, 0.07, -0.59): toes 0.456 m below the base, knees pointing backwards.

The knee is "backwards" (an invalid configuration) when the URDF knee angle exceeds
`KNEE_STRAIGHT_URDF_RAD` (the angle at which thigh and shank are aligned): the leg has
straightened through its singularity and now bends forwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet
import pybullet_data

from piars.envs.robot import kinematics
from piars.envs.robot.motor import NUM_MOTORS, MotorModel, MotorParams
from piars.errors import ConfigError

URDF_PATH = "laikago/laikago_toes_zup.urdf"
# Identical physics, low-poly visual meshes: 10x cheaper depth rendering.
URDF_LORES_PATH = "laikago/laikago_toes_zup_lores.urdf"
MOTOR_JOINT_IDS = (0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14)
TOE_LINK_IDS = (3, 7, 11, 15)
LOWER_LEG_LINK_IDS = (2, 6, 10, 14)
# Links allowed to touch the world (the rest ends an episode with "body_contact").
ALLOWED_CONTACT_LINK_IDS = frozenset(TOE_LINK_IDS + LOWER_LEG_LINK_IDS)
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
class PhysicsSettings:
    """Simulator settings, defaults chosen by measurement (docs/ROBOT_AND_CONTROLLER.md)."""

    time_step_s: float = 0.001
    solver_iterations: int = 20
    self_collision: bool = False
    # Bullet's friction pyramid instead of its cone: about 30 % faster stepping (the reference
    # also turned the cone off); the MPC plans with a pyramid too.
    cone_friction: bool = False
    gravity_mps2: float = 9.81
    foot_friction: float = 1.0
    # The URDF's 0.1 lets each stance toe resist up to 0.1 m x its normal force (~10 N m) of
    # spin, which locks the body's yaw in a trot; a rubber foot with a ~1 cm patch resists ~1 N m.
    foot_spinning_friction: float = 0.01

    def __post_init__(self) -> None:
        if not 0.0002 <= self.time_step_s <= 0.005:
            raise ConfigError(
                f"physics.time_step_s must be in [0.0002, 0.005], got {self.time_step_s}")
        if not 1 <= self.solver_iterations <= 500:
            raise ConfigError(
                f"physics.solver_iterations must be in [1, 500], got {self.solver_iterations}")
        if not self.gravity_mps2 > 0:
            raise ConfigError(f"physics.gravity_mps2 must be > 0, got {self.gravity_mps2}")
        if not self.foot_friction > 0:
            raise ConfigError(f"physics.foot_friction must be > 0, got {self.foot_friction}")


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


def rot_from_rpy(rpy: np.ndarray) -> np.ndarray:
    return kinematics._rpy_matrix(rpy[0], rpy[1], rpy[2])


class Laikago:
    """One simulated Laikago in a PyBullet client; torque-controlled through a MotorModel."""

    def __init__(
        self,
        client: int,
        physics: PhysicsSettings,
        motor: MotorParams,
        sensor_noise: SensorNoise,
        lores_visuals: bool = True,
    ) -> None:
        self.client = client
        self.physics = physics
        self.motor = MotorModel(motor, physics.time_step_s)
        self.sensor_noise = sensor_noise
        self.lores_visuals = lores_visuals
        self.body_id = -1
        self._joint_ids = list(MOTOR_JOINT_IDS)
        self._zeros12 = [0.0] * NUM_MOTORS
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
        self.applied_torques = np.zeros(NUM_MOTORS)
        self._previous_velocity_world = np.zeros(3)
        self.base_acceleration_world = np.zeros(3)
        self._noise_std: np.ndarray | None = None
        self._noise_source: SensorNoise | None = None
        self._specific_force = np.zeros(3)
        self.nominal_masses: dict[int, float] = {}
        self.nominal_inertias: dict[int, tuple[float, float, float]] = {}

    # ---------------------------------------------------------------- loading
    def load(self, position_world: np.ndarray, yaw_rad: float) -> None:
        """Load the URDF standing above position_world (the ground point under the robot)."""
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        flags = pybullet.URDF_ENABLE_CACHED_GRAPHICS_SHAPES
        if self.physics.self_collision:
            flags |= pybullet.URDF_USE_SELF_COLLISION
        start = self.standing_base_position(position_world)
        quat = pybullet.getQuaternionFromEuler((0.0, 0.0, yaw_rad))
        self.body_id = pybullet.loadURDF(
            URDF_LORES_PATH if self.lores_visuals else URDF_PATH, start, quat, flags=flags,
            useFixedBase=False, physicsClientId=self.client)
        c = self.client
        pybullet.changeDynamics(self.body_id, -1, linearDamping=0.0, angularDamping=0.0,
                                physicsClientId=c)
        for link in range(-1, 16):
            info = pybullet.getDynamicsInfo(self.body_id, link, physicsClientId=c)
            self.nominal_masses[link] = info[0]
            self.nominal_inertias[link] = tuple(info[2])
        for toe in TOE_LINK_IDS:
            pybullet.changeDynamics(self.body_id, toe, lateralFriction=self.physics.foot_friction,
                                    spinningFriction=self.physics.foot_spinning_friction,
                                    physicsClientId=c)
        # Torque control: the default velocity motors must be off.
        pybullet.setJointMotorControlArray(
            self.body_id, self._joint_ids, pybullet.VELOCITY_CONTROL, forces=self._zeros12,
            physicsClientId=c)
        for i, joint in enumerate(MOTOR_JOINT_IDS):
            pybullet.resetJointState(self.body_id, joint, STANDING_URDF[i], 0.0, physicsClientId=c)

    def adopt(self, previous: Laikago, position_world: np.ndarray, yaw_rad: float) -> None:
        """Take over `previous`'s body (still in the world) and put it back in the standing
        pose above position_world: a reset without the 0.2 s of loading the URDF again."""
        c = self.client
        self.body_id = previous.body_id
        self.nominal_masses = previous.nominal_masses
        self.nominal_inertias = previous.nominal_inertias
        start = self.standing_base_position(position_world)
        quat = pybullet.getQuaternionFromEuler((0.0, 0.0, yaw_rad))
        pybullet.resetBasePositionAndOrientation(self.body_id, start, quat, physicsClientId=c)
        pybullet.resetBaseVelocity(self.body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                                   physicsClientId=c)
        for i, joint in enumerate(MOTOR_JOINT_IDS):
            pybullet.resetJointState(self.body_id, joint, STANDING_URDF[i], 0.0, physicsClientId=c)
        for toe in TOE_LINK_IDS:
            pybullet.changeDynamics(self.body_id, toe, lateralFriction=self.physics.foot_friction,
                                    spinningFriction=self.physics.foot_spinning_friction,
                                    physicsClientId=c)

    @staticmethod
    def standing_base_position(ground_point_world: np.ndarray) -> np.ndarray:
        # Toes 1 cm above the ground, so the robot settles onto it instead of starting inside it.
        toe_depth = -kinematics.foot_positions_base(STANDING_URDF)[:, 2].mean()
        return np.asarray(ground_point_world, dtype=float) + np.array(
            [0.0, 0.0, toe_depth + TOE_RADIUS_M + 0.01])

    def set_foot_friction(self, friction: float) -> None:
        for toe in TOE_LINK_IDS:
            pybullet.changeDynamics(self.body_id, toe, lateralFriction=friction,
                                    physicsClientId=self.client)

    def set_mass_scale(self, base_mass_scale: float, leg_mass_scale: float,
                       inertia_scale: float) -> None:
        for link in range(-1, 16):
            scale = base_mass_scale if link == -1 else leg_mass_scale
            inertia = tuple(inertia_scale * scale * v for v in self.nominal_inertias[link])
            pybullet.changeDynamics(self.body_id, link, mass=self.nominal_masses[link] * scale,
                                    localInertiaDiagonal=inertia, physicsClientId=self.client)

    def settle(self, duration_s: float = 0.5) -> None:
        """Hold the standing pose with joint PD while the robot drops onto the ground."""
        steps = int(round(duration_s / self.physics.time_step_s))
        kp = np.full(NUM_MOTORS, 220.0)
        kd = np.tile(np.array([2.0, 2.0, 2.0]), 4)
        zeros = np.zeros(NUM_MOTORS)
        self.read_state()
        self.motor.reset(self.joint_angles, self.joint_velocities)
        for _ in range(steps):
            self.apply_command(STANDING_URDF, zeros, kp, kd, zeros)
            pybullet.stepSimulation(physicsClientId=self.client)
            self.read_state()
        self.motor.reset(self.joint_angles, self.joint_velocities)
        self.reset_velocity_history()

    # ------------------------------------------------------------- per step
    def read_state(self) -> None:
        """Refresh the ground-truth state with three batched queries and one contact query."""
        c = self.client
        body = self.body_id
        pos, quat = pybullet.getBasePositionAndOrientation(body, physicsClientId=c)
        lin, ang = pybullet.getBaseVelocity(body, physicsClientId=c)
        states = pybullet.getJointStates(body, self._joint_ids, physicsClientId=c)
        self.base_position_world[:] = pos
        self.base_quaternion_xyzw[:] = quat
        self.rot_world_from_base[:] = np.reshape(
            pybullet.getMatrixFromQuaternion(quat, physicsClientId=c), (3, 3))
        self.base_velocity_world[:] = lin
        self.base_angular_velocity_world[:] = ang
        self.joint_angles[:] = [s[0] for s in states]
        self.joint_velocities[:] = [s[1] for s in states]
        self.foot_contacts[:] = False
        self.foot_normal_forces_n[:] = 0.0
        self.body_contact = False
        for contact in pybullet.getContactPoints(bodyA=body, physicsClientId=c):
            if contact[2] == body:
                continue  # self-contact
            link = contact[3]
            if link in TOE_LINK_IDS:
                leg = (link - 3) // 4
                self.foot_contacts[leg] = True
                self.foot_normal_forces_n[leg] += contact[9]
            elif link not in ALLOWED_CONTACT_LINK_IDS:
                self.body_contact = True

    def read_joint_state(self) -> None:
        """Only the joint readings: all the motor PD needs between controller updates."""
        states = pybullet.getJointStates(self.body_id, self._joint_ids, physicsClientId=self.client)
        q, qd, _, _ = zip(*states, strict=True)
        self.joint_angles[:] = q
        self.joint_velocities[:] = qd

    def joint_state_is_finite(self) -> bool:
        return bool(np.isfinite(self.joint_angles).all()
                    and np.isfinite(self.joint_velocities).all())

    def reset_velocity_history(self) -> None:
        self._previous_velocity_world[:] = self.base_velocity_world
        self.base_acceleration_world[:] = 0.0

    def apply_command(self, q_des, qd_des, kp, kd, tau_ff) -> bool:
        """Send the motor model's torques; returns False (sending nothing) if any is not finite."""
        tau = self.motor.torques(self.joint_angles, self.joint_velocities, q_des, qd_des, kp, kd,
                                 tau_ff)
        if not math.isfinite(tau.dot(tau)):  # a dot product propagates NaN and inf cheaply
            return False
        self.applied_torques[:] = tau
        pybullet.setJointMotorControlArray(
            self.body_id, self._joint_ids, pybullet.TORQUE_CONTROL, forces=tau.tolist(),
            physicsClientId=self.client)
        return True

    def state_is_finite(self) -> bool:
        return bool(np.isfinite(self.base_position_world).all()
                    and np.isfinite(self.base_velocity_world).all()
                    and np.isfinite(self.joint_angles).all()
                    and np.isfinite(self.joint_velocities).all()
                    and np.abs(self.base_velocity_world).max() < 50.0
                    and np.abs(self.joint_velocities).max() < 500.0)

    def invalid_joints(self) -> bool:
        knees = self.joint_angles[2::3]
        return bool(np.any(knees > KNEE_STRAIGHT_URDF_RAD))

    def rpy(self) -> np.ndarray:
        return np.array(pybullet.getEulerFromQuaternion(self.base_quaternion_xyzw,
                                                        physicsClientId=self.client))

    def sense(self, rng: np.random.Generator, out: SensorReadings,
              elapsed_s: float) -> SensorReadings:
        """Noisy sensor readings from the ground truth of the last read_state().

        The accelerometer reports the mean acceleration since the previous call, elapsed_s ago
        (a finite difference of the base velocity), as specific force in the base frame.
        """
        self.base_acceleration_world[:] = (
            self.base_velocity_world - self._previous_velocity_world) / elapsed_s
        self._previous_velocity_world[:] = self.base_velocity_world
        n = self.sensor_noise
        if self._noise_std is None or self._noise_source is not n:
            self._noise_source = n
            self._noise_std = np.concatenate((
                np.full(3, n.rpy_rad), np.full(3, n.gyro_radps), np.full(3, n.accelerometer_mps2),
                np.full(NUM_MOTORS, n.joint_angle_rad),
                np.full(NUM_MOTORS, n.joint_velocity_radps)))
        noise = rng.standard_normal(self._noise_std.shape[0])  # one draw per step: cheaper
        noise *= self._noise_std
        rot = self.rot_world_from_base
        out.rpy_rad[:] = self.rpy() + noise[0:3]
        out.rot_world_from_base[:] = rot_from_rpy(out.rpy_rad)
        out.gyro_base_radps[:] = rot.T @ self.base_angular_velocity_world + noise[3:6]
        self._specific_force[:] = self.base_acceleration_world
        self._specific_force[2] += self.physics.gravity_mps2
        out.accelerometer_base_mps2[:] = rot.T @ self._specific_force + noise[6:9]
        np.add(self.joint_angles, noise[9:21], out=out.joint_angles_rad)
        np.add(self.joint_velocities, noise[21:33], out=out.joint_velocities_radps)
        out.foot_contacts[:] = self.foot_contacts
        return out
