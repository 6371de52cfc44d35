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

import numba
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


@numba.njit(cache=True, nogil=True)
def _filter_step(dt_s, accelerometer_base, rot, gyroscope_base, feet_base, feet_velocity_base,
                 stance, accel_var_step, odometry_var, gravity_mps2, clip_mps, v, var, buffer,
                 ring, total, raw_odometry_world, velocity_world, velocity_yaw) -> bool:
    """`COMVelocityEstimator.update`'s arithmetic on its state: v (3,), var (1,) the scalar
    covariance, buffer (n, 3) the moving average's ring, ring (2,) its count and next slot,
    total (3,) its running sum. Writes velocity_world, velocity_yaw and, when the odometry
    gives a finite measurement, raw_odometry_world (3,); returns whether it did."""
    measured = False
    rot_ok = True
    for i in range(3):
        for j in range(3):
            rot_ok = rot_ok and math.isfinite(rot[i, j])
    ax, ay, az = accelerometer_base[0], accelerometer_base[1], accelerometer_base[2]
    if rot_ok and math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az):
        v[0] += (rot[0, 0] * ax + rot[0, 1] * ay + rot[0, 2] * az) * dt_s
        v[1] += (rot[1, 0] * ax + rot[1, 1] * ay + rot[1, 2] * az) * dt_s
        v[2] += (rot[2, 0] * ax + rot[2, 1] * ay + rot[2, 2] * az - gravity_mps2) * dt_s
        var[0] += accel_var_step

    n_on = 0
    for leg in range(4):
        n_on += stance[leg]
    if n_on and rot_ok:
        rx = ry = rz = sx = sy = sz = 0.0
        for leg in range(4):
            if stance[leg]:
                rx, ry, rz = rx + feet_base[leg, 0], ry + feet_base[leg, 1], rz + feet_base[leg, 2]
                sx, sy, sz = (sx + feet_velocity_base[leg, 0], sy + feet_velocity_base[leg, 1],
                              sz + feet_velocity_base[leg, 2])
        # sum_i (v_i + omega x r_i) = sum_i v_i + omega x sum_i r_i.
        wx, wy, wz = gyroscope_base[0], gyroscope_base[1], gyroscope_base[2]
        sx += wy * rz - wz * ry
        sy += wz * rx - wx * rz
        sz += wx * ry - wy * rx
        k = -1.0 / n_on
        zx = k * (rot[0, 0] * sx + rot[0, 1] * sy + rot[0, 2] * sz)
        zy = k * (rot[1, 0] * sx + rot[1, 1] * sy + rot[1, 2] * sz)
        zz = k * (rot[2, 0] * sx + rot[2, 1] * sy + rot[2, 2] * sz)
        if math.isfinite(zx) and math.isfinite(zy) and math.isfinite(zz):
            raw_odometry_world[0], raw_odometry_world[1], raw_odometry_world[2] = zx, zy, zz
            measured = True
            # Isotropic Q, R and initial covariance keep P = var * I exactly, so the
            # 3x3 Kalman update reduces to a scalar gain.
            meas_var = odometry_var / n_on
            gain = var[0] / (var[0] + meas_var)
            v[0] += gain * (zx - v[0])
            v[1] += gain * (zy - v[1])
            v[2] += gain * (zz - v[2])
            var[0] *= 1.0 - gain

    # Moving average through a ring buffer and a running sum.
    size = buffer.shape[0]
    count, slot = ring[0], ring[1]
    if count == size:
        for i in range(3):
            total[i] -= buffer[slot, i]
    else:
        count += 1
    for i in range(3):
        buffer[slot, i] = v[i]
        total[i] += v[i]
    slot = (slot + 1) % size
    if slot == 0:  # once per window, drop the running sum's round-off
        for i in range(3):
            acc = 0.0  # Python's sum: 0 + c0 + c1 + ...
            for row in range(count):
                acc += buffer[row, i]
            total[i] = acc
    ring[0], ring[1] = count, slot
    for i in range(3):
        mean = total[i] / count
        low = -clip_mps if -clip_mps > mean else mean  # Python's min(max(mean, -clip), clip)
        velocity_world[i] = clip_mps if clip_mps < low else low
    vx, vy, vz = velocity_world[0], velocity_world[1], velocity_world[2]
    if rot_ok:
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
    else:
        c, s = 1.0, 0.0
    velocity_yaw[0] = c * vx + s * vy
    velocity_yaw[1] = -s * vx + c * vy
    velocity_yaw[2] = vz
    return measured


class COMVelocityEstimator:
    """Kalman filter: IMU acceleration prediction, leg-odometry correction, moving average."""

    def __init__(self, params: EstimatorParams | None = None) -> None:
        self.params = params if params is not None else EstimatorParams()
        # Filter state in arrays, for the compiled step (`_filter_step`).
        self._v = np.zeros(3)
        self._var = np.zeros(1)
        self._buffer = np.zeros((1, 3))
        self._buffer_dt_s = -1.0
        self._ring = np.zeros(2, dtype=np.int64)  # values in the buffer, next slot
        self._sum = np.zeros(3)
        self.velocity_world = np.zeros(3)
        self.velocity_yaw = np.zeros(3)
        self.raw_odometry_world = np.zeros(3)  # last leg-odometry measurement (diagnostics)
        self.reset()

    def reset(self) -> None:
        self._v[:] = 0.0
        self._var[0] = self.params.initial_std_mps**2
        self._ring[:] = 0
        self._sum[:] = 0.0
        self.velocity_world = np.zeros(3)
        self.velocity_yaw = np.zeros(3)
        self.raw_odometry_world = np.zeros(3)

    def _resize_buffer(self, dt_s: float) -> None:
        n = max(1, int(round(self.params.moving_average_window_s / dt_s)))
        self._buffer = np.zeros((n, 3))
        self._buffer_dt_s = dt_s
        self._ring[:] = 0
        self._sum[:] = 0.0
        # The per-step prediction variance, (sigma_a dt)^2, as Python computes it.
        self._accel_var_step = (self.params.accel_noise_mps2 * dt_s) ** 2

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
        raw_odometry = np.empty(3)
        velocity_world = np.empty(3)
        velocity_yaw = np.empty(3)
        f64 = np.float64
        measured = _filter_step(
            float(dt_s), np.asarray(accelerometer_base, dtype=f64).reshape(3),
            np.asarray(rot_world_from_base, dtype=f64).reshape(3, 3),
            np.asarray(gyroscope_base, dtype=f64).reshape(3),
            np.asarray(foot_positions_base, dtype=f64).reshape(NUM_LEGS, 3),
            np.asarray(foot_velocities_base, dtype=f64).reshape(NUM_LEGS, 3),
            np.asarray(stance, dtype=bool).reshape(NUM_LEGS), self._accel_var_step,
            p.odometry_noise_mps**2, float(p.gravity_mps2), float(p.velocity_clip_mps), self._v,
            self._var, self._buffer, self._ring, self._sum, raw_odometry, velocity_world,
            velocity_yaw)
        if measured:
            self.raw_odometry_world = raw_odometry
        self.velocity_world = velocity_world
        self.velocity_yaw = velocity_yaw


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
    # numpy's product (its BLAS rounding is what the trajectory digests hold), then its mean
    # as numpy computes it for up to four values, a sum in order over the count, without
    # np.mean's overhead.
    feet_z_world = (np.asarray(foot_positions_base, dtype=np.float64)[on] @ rot[2]).tolist()
    total = feet_z_world[0]
    for z in feet_z_world[1:]:
        total += z
    height = -(total / len(feet_z_world))
    return height if math.isfinite(height) else float(previous_m)
