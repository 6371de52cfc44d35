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
        self._v = [0.0, 0.0, 0.0]
        self._var = 1.0
        self._buffer: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)]
        self._buffer_dt_s = -1.0
        self._count = 0
        self._next = 0
        self._sum = [0.0, 0.0, 0.0]
        self.velocity_world = np.zeros(3)
        self.velocity_yaw = np.zeros(3)
        self.raw_odometry_world = np.zeros(3)  # last leg-odometry measurement (diagnostics)
        self.reset()

    def reset(self) -> None:
        self._v = [0.0, 0.0, 0.0]
        self._var = self.params.initial_std_mps**2
        self._count = 0
        self._next = 0
        self._sum = [0.0, 0.0, 0.0]
        self.velocity_world = np.zeros(3)
        self.velocity_yaw = np.zeros(3)
        self.raw_odometry_world = np.zeros(3)

    def _resize_buffer(self, dt_s: float) -> None:
        n = max(1, int(round(self.params.moving_average_window_s / dt_s)))
        self._buffer = [(0.0, 0.0, 0.0)] * n
        self._buffer_dt_s = dt_s
        self._count = 0
        self._next = 0
        self._sum = [0.0, 0.0, 0.0]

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
        if abs(dt_s - self._buffer_dt_s) > 1e-9 * max(dt_s, 1.0):
            self._resize_buffer(dt_s)
        p = self.params
        # Plain floats throughout: on 3-vectors they are several times faster than numpy.
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            np.asarray(rot_world_from_base, dtype=np.float64).ravel().tolist()
        )
        rot_ok = all(map(math.isfinite, (r00, r01, r02, r10, r11, r12, r20, r21, r22)))
        ax, ay, az = np.asarray(accelerometer_base, dtype=np.float64).tolist()
        v = self._v
        if rot_ok and all(map(math.isfinite, (ax, ay, az))):
            v[0] += (r00 * ax + r01 * ay + r02 * az) * dt_s
            v[1] += (r10 * ax + r11 * ay + r12 * az) * dt_s
            v[2] += (r20 * ax + r21 * ay + r22 * az - p.gravity_mps2) * dt_s
            self._var += (p.accel_noise_mps2 * dt_s) ** 2

        on = np.asarray(stance, dtype=bool).reshape(NUM_LEGS).tolist()
        n_on = sum(on)
        if n_on and rot_ok:
            feet = np.asarray(foot_positions_base, dtype=np.float64).tolist()
            feet_vel = np.asarray(foot_velocities_base, dtype=np.float64).tolist()
            rx = ry = rz = sx = sy = sz = 0.0
            for leg in range(NUM_LEGS):
                if on[leg]:
                    fx, fy, fz = feet[leg]
                    gx, gy, gz = feet_vel[leg]
                    rx, ry, rz = rx + fx, ry + fy, rz + fz
                    sx, sy, sz = sx + gx, sy + gy, sz + gz
            # sum_i (v_i + omega x r_i) = sum_i v_i + omega x sum_i r_i.
            wx, wy, wz = np.asarray(gyroscope_base, dtype=np.float64).tolist()
            sx += wy * rz - wz * ry
            sy += wz * rx - wx * rz
            sz += wx * ry - wy * rx
            k = -1.0 / n_on
            zx = k * (r00 * sx + r01 * sy + r02 * sz)
            zy = k * (r10 * sx + r11 * sy + r12 * sz)
            zz = k * (r20 * sx + r21 * sy + r22 * sz)
            if math.isfinite(zx) and math.isfinite(zy) and math.isfinite(zz):
                self.raw_odometry_world = np.array([zx, zy, zz])
                # Isotropic Q, R and initial covariance keep P = var * I exactly, so the
                # 3x3 Kalman update reduces to a scalar gain.
                meas_var = p.odometry_noise_mps**2 / n_on
                gain = self._var / (self._var + meas_var)
                v[0] += gain * (zx - v[0])
                v[1] += gain * (zy - v[1])
                v[2] += gain * (zz - v[2])
                self._var *= 1.0 - gain

        # Moving average through a ring buffer and a running sum.
        buf = self._buffer
        total = self._sum
        if self._count == len(buf):
            old = buf[self._next]
            total[0] -= old[0]
            total[1] -= old[1]
            total[2] -= old[2]
        else:
            self._count += 1
        buf[self._next] = (v[0], v[1], v[2])
        total[0] += v[0]
        total[1] += v[1]
        total[2] += v[2]
        self._next = (self._next + 1) % len(buf)
        if self._next == 0:  # once per window, drop the running sum's round-off
            total[:] = [sum(c) for c in zip(*buf[: self._count], strict=True)]
        clip = p.velocity_clip_mps
        vx, vy, vz = (min(max(c / self._count, -clip), clip) for c in total)
        self.velocity_world = np.array([vx, vy, vz])
        if rot_ok:
            yaw = math.atan2(r10, r00)
            c, s = math.cos(yaw), math.sin(yaw)
        else:
            c, s = 1.0, 0.0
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
