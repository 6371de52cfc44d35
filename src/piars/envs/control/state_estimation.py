"""CoM velocity (Kalman filter of IMU and leg odometry) and CoM height from the stance feet.

The filter state is the base velocity in the world frame. Prediction integrates the IMU:
v += (R f + g) dt, with f the specific force in the base frame; the process noise models the
accelerometer noise, Q = (sigma_a dt)^2 I. Correction uses leg odometry: a stance foot is at rest
in the world, so v = -R (v_foot_rel + omega x r_foot) for each stance foot; their mean is one
measurement with noise sigma_v^2 / n_stance I. The estimate then goes through a short moving
average and a clip. Sensor noise is added upstream (robot sensor layer), not here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from piars.errors import ConfigError

NUM_LEGS = 4


@dataclass(frozen=True)
class EstimatorParams:
    accel_noise_mps2: float = 2.0  # accelerometer noise plus unmodelled accelerations, std
    odometry_noise_mps: float = 0.1  # one leg's velocity measurement noise (slip, joint rates), std
    initial_std_mps: float = 0.1
    moving_average_window_s: float = 0.02
    velocity_clip_mps: float = 1.5  # safety clip on each component of the output
    gravity_mps2: float = 9.81

    def __post_init__(self) -> None:
        for name in (
            "accel_noise_mps2",
            "odometry_noise_mps",
            "initial_std_mps",
            "velocity_clip_mps",
            "gravity_mps2",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(
                    f"EstimatorParams.{name} must be a positive number, got {value!r}"
                )
        if not (np.isfinite(self.moving_average_window_s) and self.moving_average_window_s >= 0.0):
            raise ConfigError(
                "EstimatorParams.moving_average_window_s must be >= 0, "
                f"got {self.moving_average_window_s!r}"
            )


def yaw_of(rot_world_from_base: np.ndarray) -> float:
    """Heading of the base x axis projected on the ground (R = Rz Ry Rx)."""
    return math.atan2(rot_world_from_base[1, 0], rot_world_from_base[0, 0])


class COMVelocityEstimator:
    """Kalman filter: IMU acceleration prediction, leg-odometry correction, moving average."""

    def __init__(self, params: EstimatorParams | None = None) -> None:
        self.params = params if params is not None else EstimatorParams()
        self._gravity_world = np.array([0.0, 0.0, -self.params.gravity_mps2])
        self._v = np.zeros(3)
        self._var = 1.0
        self._buffer = np.zeros((1, 3))
        self._buffer_dt_s = -1.0
        self._count = 0
        self._next = 0
        self._sum = np.zeros(3)
        self.velocity_world = np.zeros(3)
        self.velocity_yaw = np.zeros(3)
        self.raw_odometry_world = np.zeros(3)  # last leg-odometry measurement (diagnostics)
        self.reset()

    def reset(self) -> None:
        self._v[:] = 0.0
        self._var = self.params.initial_std_mps**2
        self._count = 0
        self._next = 0
        self._sum = np.zeros(3)
        self.velocity_world = np.zeros(3)
        self.velocity_yaw = np.zeros(3)
        self.raw_odometry_world = np.zeros(3)

    def _resize_buffer(self, dt_s: float) -> None:
        n = max(1, int(round(self.params.moving_average_window_s / dt_s)))
        self._buffer = np.zeros((n, 3))
        self._buffer_dt_s = dt_s
        self._count = 0
        self._next = 0
        self._sum = np.zeros(3)

    def update(
        self,
        dt_s: float,
        accelerometer_base: np.ndarray,
        rot_world_from_base: np.ndarray,
        gyroscope_base: np.ndarray,
        foot_positions_base: np.ndarray,
        foot_velocities_base: np.ndarray,
        stance: np.ndarray,
    ) -> None:
        """One filter step. Non-finite inputs are skipped (the estimate is kept)."""
        if not dt_s > 0.0:
            raise ConfigError(f"dt_s must be positive, got {dt_s!r}")
        rot = np.asarray(rot_world_from_base, dtype=np.float64)
        acc = np.asarray(accelerometer_base, dtype=np.float64)
        gyro = np.asarray(gyroscope_base, dtype=np.float64)
        feet = np.asarray(foot_positions_base, dtype=np.float64)
        feet_vel = np.asarray(foot_velocities_base, dtype=np.float64)
        on = np.asarray(stance, dtype=bool).reshape(NUM_LEGS)
        if abs(dt_s - self._buffer_dt_s) > 1e-9 * max(dt_s, 1.0):
            self._resize_buffer(dt_s)
        p = self.params

        rot_ok = bool(np.isfinite(rot).all())
        if rot_ok and np.isfinite(acc).all():
            self._v += (rot @ acc + self._gravity_world) * dt_s
            self._var += (p.accel_noise_mps2 * dt_s) ** 2

        n_on = int(np.count_nonzero(on))
        if n_on and rot_ok:
            if n_on == NUM_LEGS:
                r_sum = feet.sum(axis=0)
                v_sum = feet_vel.sum(axis=0)
            else:
                r_sum = feet[on].sum(axis=0)
                v_sum = feet_vel[on].sum(axis=0)
            # sum_i (v_i + omega x r_i) = sum_i v_i + omega x sum_i r_i.
            wx, wy, wz = gyro
            rx, ry, rz = r_sum
            v_sum += (wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx)
            z = rot @ v_sum
            z *= -1.0 / n_on
            if np.isfinite(z).all():
                self.raw_odometry_world = z
                # Isotropic Q, R and initial covariance keep P = var * I exactly, so the
                # 3x3 Kalman update reduces to a scalar gain.
                meas_var = p.odometry_noise_mps**2 / n_on
                gain = self._var / (self._var + meas_var)
                self._v += gain * (z - self._v)
                self._var *= 1.0 - gain

        # Moving average through a ring buffer and a running sum.
        buf = self._buffer
        if self._count == len(buf):
            self._sum -= buf[self._next]
        else:
            self._count += 1
        buf[self._next] = self._v
        self._sum += self._v
        self._next = (self._next + 1) % len(buf)
        clip = p.velocity_clip_mps
        vw = np.minimum(np.maximum(self._sum / self._count, -clip), clip)
        self.velocity_world = vw
        if rot_ok:
            yaw = math.atan2(rot[1, 0], rot[0, 0])
            c, s = math.cos(yaw), math.sin(yaw)
        else:
            c, s = 1.0, 0.0
        vx, vy, vz = vw
        self.velocity_yaw = np.array([c * vx + s * vy, -s * vx + c * vy, vz])


def estimate_com_height(
    foot_positions_base: np.ndarray,
    rot_world_from_base: np.ndarray,
    stance: np.ndarray,
    previous_m: float,
) -> float:
    """Height of the base above the mean of the stance feet along world z; previous if none."""
    on = np.asarray(stance, dtype=bool).reshape(NUM_LEGS)
    if not on.any():
        return float(previous_m)
    rot = np.asarray(rot_world_from_base, dtype=np.float64)
    feet_z_world = np.asarray(foot_positions_base, dtype=np.float64)[on] @ rot[2]
    height = -float(feet_z_world.mean())
    return height if math.isfinite(height) else float(previous_m)
