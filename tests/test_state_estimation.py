"""CoM velocity estimator and CoM height on synthetic motions with known ground truth."""

import numpy as np
import pytest

from piars.envs.control.state_estimation import (
    COMVelocityEstimator,
    EstimatorParams,
    estimate_com_height,
)
from piars.errors import ConfigError

G = 9.81
FEET_WORLD_REL = np.array(
    [[0.17, -0.12, -0.45], [0.17, 0.12, -0.45], [-0.24, -0.12, -0.45], [-0.24, 0.12, -0.45]]
)


def rot_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cz, sz = np.cos(yaw), np.sin(yaw)
    cy, sy = np.cos(pitch), np.sin(pitch)
    cx, sx = np.cos(roll), np.sin(roll)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def synthetic_walk(v_world: np.ndarray, yaw_rate: float, steps: int, dt: float):
    """Constant world velocity, constant yaw rate, fixed roll/pitch; trot-like stance changes.

    Yields exact sensor readings: specific force, orientation, gyro (body), foot positions and
    foot velocities relative to the base (base frame), stance flags, and the true velocity.
    """
    roll, pitch = 0.04, -0.03
    omega_world = np.array([0.0, 0.0, yaw_rate])
    base0 = np.array([0.0, 0.0, 0.45])
    feet_world = base0 + FEET_WORLD_REL
    for k in range(steps):
        t = k * dt
        rot = rot_zyx(0.3 + yaw_rate * t, pitch, roll)
        base = base0 + v_world * t
        phase = (t % 0.5) / 0.5
        diag_a = phase < 0.6 or phase > 0.9
        diag_b = 0.5 <= phase or phase < 0.1
        stance = np.array([diag_a, diag_b, diag_b, diag_a])
        # Swing feet are re-planted under the base when they land: keep them moving with it.
        feet_world = np.where(stance[:, None], feet_world, base + FEET_WORLD_REL)
        r_base = (rot.T @ (feet_world - base).T).T
        gyro = rot.T @ omega_world
        rel_vel = -np.cross(gyro, r_base) - rot.T @ v_world
        acc = rot.T @ np.array([0.0, 0.0, G])
        yield dt, acc, rot, gyro, r_base, rel_vel, stance, v_world


def test_converges_to_true_velocity_with_exact_inputs() -> None:
    v_true = np.array([0.35, -0.1, 0.02])
    est = COMVelocityEstimator()
    for args in synthetic_walk(v_true, 0.2, 1000, 0.001):
        est.update(*args[:-1])
    np.testing.assert_allclose(est.velocity_world, v_true, atol=1e-4)
    yaw = 0.3 + 0.2 * 0.999
    c, s = np.cos(yaw), np.sin(yaw)
    v_yaw = np.array([c * v_true[0] + s * v_true[1], -s * v_true[0] + c * v_true[1], v_true[2]])
    np.testing.assert_allclose(est.velocity_yaw, v_yaw, atol=1e-4)


def test_noisy_inputs_beat_raw_odometry() -> None:
    rng = np.random.default_rng(3)
    v_true = np.array([0.3, 0.05, 0.0])
    est = COMVelocityEstimator()
    err_est, err_raw = [], []
    for k, (dt, acc, rot, gyro, r, vel, stance, _) in enumerate(
        synthetic_walk(v_true, 0.1, 3000, 0.001)
    ):
        acc_n = acc + rng.normal(0.0, 0.5, 3)
        gyro_n = gyro + rng.normal(0.0, 0.05, 3)
        vel_n = vel + rng.normal(0.0, 0.1, vel.shape)
        est.update(dt, acc_n, rot, gyro_n, r, vel_n, stance)
        if k > 500:
            err_est.append(est.velocity_world - v_true)
            err_raw.append(est.raw_odometry_world - v_true)
    rms_est = np.sqrt(np.mean(np.square(err_est)))
    rms_raw = np.sqrt(np.mean(np.square(err_raw)))
    assert rms_est < 0.25 * rms_raw
    assert rms_est < 0.02


def test_prediction_only_without_stance() -> None:
    est = COMVelocityEstimator(EstimatorParams(moving_average_window_s=0.0))
    rot = np.eye(3)
    feet = FEET_WORLD_REL.copy()
    # 1 m/s^2 forward for 0.1 s with all feet in the air: v = 0.1 m/s.
    for _ in range(100):
        est.update(
            0.001,
            np.array([1.0, 0.0, G]),
            rot,
            np.zeros(3),
            feet,
            np.zeros((4, 3)),
            np.zeros(4, dtype=bool),
        )
    np.testing.assert_allclose(est.velocity_world, [0.1, 0.0, 0.0], atol=1e-9)
    est.reset()
    assert np.all(est.velocity_world == 0.0)


def test_clip_and_bad_input() -> None:
    est = COMVelocityEstimator(EstimatorParams(velocity_clip_mps=0.5))
    v = np.array([2.0, 0.0, 0.0])
    for args in synthetic_walk(v, 0.0, 300, 0.001):
        est.update(*args[:-1])
    assert est.velocity_world[0] == pytest.approx(0.5)
    with pytest.raises(ConfigError):
        EstimatorParams(odometry_noise_mps=0.0)
    with pytest.raises(ConfigError):
        est.update(
            0.0,
            np.zeros(3),
            np.eye(3),
            np.zeros(3),
            FEET_WORLD_REL,
            np.zeros((4, 3)),
            np.ones(4, dtype=bool),
        )


def test_non_finite_measurement_is_skipped() -> None:
    est = COMVelocityEstimator()
    v_true = np.array([0.2, 0.0, 0.0])
    for args in synthetic_walk(v_true, 0.0, 500, 0.001):
        est.update(*args[:-1])
    dt, acc, rot, gyro, r, vel, stance, _ = next(synthetic_walk(v_true, 0.0, 1, 0.001))
    vel = vel.copy()
    vel[0, 0] = np.nan
    est.update(dt, acc, rot, gyro, r, vel, stance)
    assert np.all(np.isfinite(est.velocity_world))
    np.testing.assert_allclose(est.velocity_world, v_true, atol=1e-3)


def test_com_height_from_stance_feet() -> None:
    rot = rot_zyx(0.7, 0.1, -0.05)
    base = np.array([1.0, 2.0, 0.44])
    feet_world = np.array([[1.2, 1.9, 0.0], [1.2, 2.1, 0.0], [0.8, 1.9, 0.0], [0.8, 2.1, 0.05]])
    feet_base = (rot.T @ (feet_world - base).T).T
    stance = np.array([True, True, True, False])
    assert estimate_com_height(feet_base, rot, stance, 0.3) == pytest.approx(0.44, abs=1e-12)
    assert estimate_com_height(feet_base, rot, np.ones(4, bool), 0.3) == pytest.approx(
        0.44 - 0.0125, abs=1e-12
    )
    assert estimate_com_height(feet_base, rot, np.zeros(4, bool), 0.3) == 0.3
