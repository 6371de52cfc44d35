"""The MPC's linear model written out as matrices, for the tests that check the condensed QP
against it (the controller builds the QP from the accelerations in closed form and never forms
these matrices)."""

from __future__ import annotations

import math

import numpy as np

from piars.envs.control.mpc import NUM_LEGS, STATE_DIM, MPCParams, rotation_roll_pitch


def continuous_model(params: MPCParams, roll_rad: float, pitch_rad: float,
                     foot_positions_yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A_c, B_c) of the 13-state model (angles, position, angular rate, velocity, -g)
    linearised at the given attitude, yaw frame."""
    a_c = np.zeros((STATE_DIM, STATE_DIM))
    a_c[3:6, 9:12] = np.eye(3)
    a_c[11, 12] = 1.0
    cp = math.cos(pitch_rad)
    # Euler-angle rates from the world angular velocity for R = Rz Ry Rx at yaw = 0.
    a_c[0:3, 6:9] = [[1.0 / cp, 0.0, 0.0], [0.0, 1.0, 0.0], [math.tan(pitch_rad), 0.0, 1.0]]
    rot = rotation_roll_pitch(roll_rad, pitch_rad)
    inv_inertia_body = 1.0 / np.asarray(params.inertia_body_kgm2, dtype=np.float64)
    inv_inertia_yaw = (rot * inv_inertia_body) @ rot.T
    r = foot_positions_yaw
    # Cross-product matrices [r]x (r x f = [r]x f) of all four lever arms at once.
    skew = np.zeros((NUM_LEGS, 3, 3))
    skew[:, 0, 1] = -r[:, 2]
    skew[:, 0, 2] = r[:, 1]
    skew[:, 1, 0] = r[:, 2]
    skew[:, 1, 2] = -r[:, 0]
    skew[:, 2, 0] = -r[:, 1]
    skew[:, 2, 1] = r[:, 0]
    b_c = np.zeros((STATE_DIM, 3 * NUM_LEGS))
    for leg in range(NUM_LEGS):
        b_c[9:12, 3 * leg: 3 * leg + 3] = np.eye(3) / params.mass_kg
    b_c[6:9, :] = np.matmul(inv_inertia_yaw, skew).transpose(1, 0, 2).reshape(3, 12)
    return a_c, b_c


def zero_order_hold(a_c: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """expm(A dt) and its integral: three terms each, since A^3 = 0 for this model."""
    a2 = a_c @ a_c
    eye = np.eye(a_c.shape[0])
    a_d = eye + a_c * dt_s + a2 * (dt_s**2 / 2.0)
    gamma = eye * dt_s + a_c * (dt_s**2 / 2.0) + a2 * (dt_s**3 / 6.0)
    return a_d, gamma


def discrete_model(params: MPCParams, roll_rad: float, pitch_rad: float,
                   foot_positions_yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold (A_d, B_d) of the model linearised at the given attitude."""
    a_c, b_c = continuous_model(params, roll_rad, pitch_rad, foot_positions_yaw)
    a_d, gamma = zero_order_hold(a_c, params.dt_s)
    return a_d, gamma @ b_c
