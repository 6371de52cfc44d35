"""Hybrid PD + feed-forward motor model of the Laikago's 12 motors.

Per motor: tau = strength * clip(-kp (q - q_des) - kd (qd - qd_des) + tau_ff, +-limit).
The PD acts on joint readings delayed by `latency_s` (rounded to physics steps), as a real
motor driver sees encoder readings a little late. Swing legs use kp 220, kd (0.3, 2, 2) per
leg (the reference MPC wrapper's gains); stance legs use kp 0, the same kd and the MPC's J^T f
as tau_ff. Angles are URDF joint angles (see `piars.envs.robot.laikago`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from piars.errors import ConfigError

NUM_MOTORS = 12


@dataclass(frozen=True)
class MotorParams:
    swing_kp: float = 220.0
    kd_per_leg: tuple[float, float, float] = (0.3, 2.0, 2.0)  # abduction, hip, knee
    torque_limit_nm: float = 30.0
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.swing_kp >= 0:
            raise ConfigError(f"motor.swing_kp must be >= 0, got {self.swing_kp}")
        if len(self.kd_per_leg) != 3 or min(self.kd_per_leg) < 0:
            raise ConfigError(f"motor.kd_per_leg must be 3 values >= 0, got {self.kd_per_leg}")
        if not self.torque_limit_nm > 0:
            raise ConfigError(f"motor.torque_limit_nm must be > 0, got {self.torque_limit_nm}")
        if not 0 <= self.latency_s <= 0.05:
            raise ConfigError(f"motor.latency_s must be in [0, 0.05], got {self.latency_s}")


class MotorModel:
    """Turns a hybrid command (q_des, qd_des, kp, kd, tau_ff), each (12,), into torques."""

    def __init__(self, params: MotorParams, time_step_s: float) -> None:
        self.params = params
        self.time_step_s = time_step_s
        self.strength = np.ones(NUM_MOTORS)
        self.gain_scale = 1.0
        self._tau = np.zeros(NUM_MOTORS)
        self._work = np.zeros(NUM_MOTORS)
        self.set_latency(params.latency_s)

    def set_latency(self, latency_s: float) -> None:
        self.latency_steps = int(round(latency_s / self.time_step_s))
        size = self.latency_steps + 1
        self._q_history = np.zeros((size, NUM_MOTORS))
        self._qd_history = np.zeros((size, NUM_MOTORS))
        self._head = 0
        self._filled = 0

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        self._q_history[:] = q
        self._qd_history[:] = qd
        self._head = 0
        self._filled = self._q_history.shape[0]

    def delayed_state(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Record the newest reading and return the one `latency_steps` old."""
        if self.latency_steps == 0:
            return q, qd
        size = self._q_history.shape[0]
        self._head = (self._head + 1) % size
        self._q_history[self._head] = q
        self._qd_history[self._head] = qd
        oldest = (self._head + 1) % size  # the slot that is latency_steps behind
        return self._q_history[oldest], self._qd_history[oldest]

    def torques(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        q_des: np.ndarray,
        qd_des: np.ndarray,
        kp: np.ndarray,
        kd: np.ndarray,
        tau_ff: np.ndarray,
    ) -> np.ndarray:
        """Torques (12,); the returned array is reused by the next call."""
        q_seen, qd_seen = self.delayed_state(q, qd)
        # Preallocated buffers and plain ufuncs: this runs every physics step.
        tau = self._tau
        work = self._work
        np.subtract(q_seen, q_des, out=tau)
        tau *= kp
        np.subtract(qd_seen, qd_des, out=work)
        work *= kd
        tau += work
        tau *= -self.gain_scale
        tau += tau_ff
        limit = self.params.torque_limit_nm
        np.minimum(tau, limit, out=tau)
        np.maximum(tau, -limit, out=tau)
        tau *= self.strength
        return tau
