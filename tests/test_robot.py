"""Laikago model: motor model, loading and settling, sensors, invalid-state detection."""

import numpy as np
import pytest

from piars.envs.physics import ENGINES, MotorCommand, make_world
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


@pytest.fixture(params=ENGINES)
def world(request):
    made = make_world(request.param, PhysicsSettings())
    made.reset()
    FlatScene().build(made, np.random.default_rng(0))
    yield made
    made.close()


def _robot(world, yaw_rad=0.0, noise=None) -> Laikago:
    robot = Laikago(world, PhysicsSettings(), MotorParams(),
                    SensorNoise() if noise is None else noise)
    robot.load(np.zeros(3), yaw_rad)
    world.finalize()
    robot.set_motor_model()
    return robot


def test_settles_onto_the_ground_standing(world):
    robot = _robot(world, 0.3)
    robot.read_state()
    start_height = robot.base_position_world[2]
    assert not robot.foot_contacts.any()  # spawned above the ground, not inside it
    robot.settle(0.5)
    assert robot.foot_contacts.all()
    assert 0.45 < robot.base_position_world[2] < 0.5
    assert robot.base_position_world[2] < start_height
    np.testing.assert_allclose(robot.joint_angles, STANDING_URDF, atol=0.05)
    assert abs(robot.rpy()[2] - 0.3) < 0.01
    assert not robot.body_contact and not robot.invalid_joints() and robot.state_is_finite()
    # The stance carries the robot's weight.
    assert 0.9 * 25.6 * 9.81 < robot.foot_normal_forces_n.sum() < 1.1 * 25.6 * 9.81


def test_zero_torque_collapses_so_default_motors_are_off(world):
    robot = _robot(world)
    robot.settle(0.2)
    zeros = np.zeros(12)
    assert world.set_motor_command(MotorCommand(zeros, zeros, zeros, zeros, zeros))
    world.advance(round(0.8 / world.time_step_s))
    robot.read_state()
    assert robot.base_position_world[2] < 0.3  # nothing holds it up
    assert robot.body_contact  # the chassis or thighs touch the ground


def test_torque_limit_and_strength_reach_the_joints(world):
    robot = _robot(world)
    robot.settle(0.2)
    robot.set_motor_model(strength=np.full(12, 0.5))
    zeros = np.zeros(12)
    tau_ff = np.full(12, 100.0)  # beyond the 30 N m limit
    assert world.set_motor_command(MotorCommand(robot.joint_angles.copy(), zeros, zeros, zeros,
                                                tau_ff))
    world.advance(1)
    np.testing.assert_allclose(robot.applied_torques, 15.0, rtol=1e-6)


def test_non_finite_commands_are_refused(world):
    robot = _robot(world)
    zeros = np.zeros(12)
    bad = zeros.copy()
    bad[4] = np.nan
    assert not world.set_motor_command(MotorCommand(STANDING_URDF, zeros, zeros, zeros, bad))
    assert world.set_motor_command(MotorCommand(STANDING_URDF, zeros, zeros, zeros, zeros))
    assert robot is not None


def test_sensor_noise_is_configurable_and_seeded(world):
    robot = _robot(world, noise=SensorNoise().scaled(0.0))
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
    robot = _robot(world)
    robot.read_state()
    assert not robot.invalid_joints()
    robot.joint_angles[2] = KNEE_STRAIGHT_URDF_RAD + 0.05
    assert robot.invalid_joints()


def test_quaternion_helpers_match_pybullet():
    import pybullet

    from piars.envs.robot.laikago import rotation_from_quaternion, rpy_from_quaternion

    rng = np.random.default_rng(0)
    for _ in range(20):
        rpy = rng.uniform([-1.0, -1.4, -3.0], [1.0, 1.4, 3.0])
        quat = pybullet.getQuaternionFromEuler(rpy.tolist())
        np.testing.assert_allclose(rpy_from_quaternion(quat), pybullet.getEulerFromQuaternion(quat),
                                   atol=1e-12)
        np.testing.assert_allclose(rotation_from_quaternion(quat).ravel(),
                                   pybullet.getMatrixFromQuaternion(quat), atol=1e-12)
