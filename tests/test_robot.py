"""Laikago model: motor model, loading and settling, sensors, invalid-state detection."""

import numpy as np
import pybullet
import pytest

from piars.envs.robot.laikago import (
    KNEE_STRAIGHT_URDF_RAD,
    STANDING_URDF,
    Laikago,
    PhysicsSettings,
    SensorNoise,
    SensorReadings,
)
from piars.envs.robot.motor import MotorModel, MotorParams
from piars.envs.scene import FlatScene
from piars.errors import ConfigError


def test_motor_model_pd_clip_strength():
    motor = MotorModel(MotorParams(), 0.001)
    q = np.zeros(12)
    qd = np.ones(12)
    kp = np.full(12, 220.0)
    kd = np.full(12, 2.0)
    tau = motor.torques(q, qd, np.full(12, 0.01), np.zeros(12), kp, kd, np.zeros(12))
    np.testing.assert_allclose(tau, 220 * 0.01 - 2.0)
    tau = motor.torques(q, qd, np.full(12, 1.0), np.zeros(12), kp, kd, np.zeros(12))
    np.testing.assert_allclose(tau, 30.0)  # torque limit
    motor.strength = np.full(12, 0.5)
    tau = motor.torques(q, np.zeros(12), q, q, kp, kd, np.full(12, -100.0))
    np.testing.assert_allclose(tau, -15.0)


def test_motor_latency_delays_readings():
    motor = MotorModel(MotorParams(latency_s=0.003), 0.001)
    motor.reset(np.zeros(12), np.zeros(12))
    kp = np.full(12, 1.0)
    zeros = np.zeros(12)
    outputs = []
    for step in range(6):
        q = np.full(12, float(step + 1))
        outputs.append(motor.torques(q, zeros, zeros, zeros, kp, zeros, zeros)[0])
    # The PD sees the reading from 3 steps earlier (zeros before the first reading).
    assert outputs == [0.0, 0.0, 0.0, -1.0, -2.0, -3.0]


def test_bad_params_raise_config_error():
    with pytest.raises(ConfigError, match="torque_limit"):
        MotorParams(torque_limit_nm=0)
    with pytest.raises(ConfigError, match="solver_iterations"):
        PhysicsSettings(solver_iterations=0)


@pytest.fixture()
def world():
    client = pybullet.connect(pybullet.DIRECT)
    pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
    pybullet.setPhysicsEngineParameter(fixedTimeStep=0.001, numSolverIterations=20,
                                       physicsClientId=client)
    FlatScene().build(client, np.random.default_rng(0))
    yield client
    pybullet.disconnect(client)


def test_settles_onto_the_ground_standing(world):
    robot = Laikago(world, PhysicsSettings(), MotorParams(), SensorNoise())
    robot.load(np.zeros(3), 0.3)
    robot.read_state()
    start_height = robot.base_position_world[2]
    robot.read_state()
    assert not robot.foot_contacts.any()  # spawned above the ground, not inside it
    robot.settle(0.5)
    assert robot.foot_contacts.all()
    assert 0.45 < robot.base_position_world[2] < 0.5
    assert robot.base_position_world[2] < start_height
    np.testing.assert_allclose(robot.joint_angles, STANDING_URDF, atol=0.05)
    assert abs(robot.rpy()[2] - 0.3) < 0.01
    assert not robot.body_contact and not robot.invalid_joints() and robot.state_is_finite()


def test_zero_torque_collapses_so_default_motors_are_off(world):
    robot = Laikago(world, PhysicsSettings(), MotorParams(), SensorNoise())
    robot.load(np.zeros(3), 0.0)
    robot.settle(0.2)
    zeros = np.zeros(12)
    for _ in range(800):
        robot.apply_command(zeros, zeros, zeros, zeros, zeros)
        pybullet.stepSimulation(physicsClientId=world)
    robot.read_state()
    assert robot.base_position_world[2] < 0.3  # nothing holds it up
    assert robot.body_contact  # the chassis or thighs touch the ground


def test_sensor_noise_is_configurable_and_seeded(world):
    robot = Laikago(world, PhysicsSettings(), MotorParams(), SensorNoise().scaled(0.0))
    robot.load(np.zeros(3), 0.0)
    robot.settle(0.2)
    clean = robot.sense(np.random.default_rng(0), SensorReadings(), 0.001)
    np.testing.assert_allclose(clean.joint_angles_rad, robot.joint_angles)
    np.testing.assert_allclose(clean.rpy_rad, robot.rpy(), atol=1e-12)
    np.testing.assert_allclose(clean.accelerometer_base_mps2, [0, 0, 9.81], atol=0.3)
    robot.sensor_noise = SensorNoise(joint_angle_rad=0.01)
    a = [robot.sense(np.random.default_rng(5), SensorReadings(), 0.001).joint_angles_rad.copy()
         for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])
    noise = np.concatenate([robot.sense(np.random.default_rng(i), SensorReadings(), 0.001)
                            .joint_angles_rad - robot.joint_angles for i in range(50)])
    assert 0.008 < noise.std() < 0.012


def test_invalid_joint_detection(world):
    robot = Laikago(world, PhysicsSettings(), MotorParams(), SensorNoise())
    robot.load(np.zeros(3), 0.0)
    robot.read_state()
    assert not robot.invalid_joints()
    robot.joint_angles[2] = KNEE_STRAIGHT_URDF_RAD + 0.05
    assert robot.invalid_joints()
