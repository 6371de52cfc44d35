"""Analytic leg kinematics of the Laikago (`laikago_toes_zup.urdf`), all four legs at once.

Angles are URDF joint angles (what PyBullet reports); `piars.envs.robot.laikago` converts them
to and from the Unitree SDK convention. Positions are of the toe-sphere centre (the `toe*` link
origin) in the base frame (x forward, y left, z up, origin at the chassis link frame, which is
also the chassis centre of mass). Arrays are (4, 3): legs FR, FL, RR, RL; joints abduction, hip,
knee.

Chain per leg, taken from the URDF joint origins:
    foot = hip_origin + R0 @ Rz(sigma * q_abd) @ (t_hip + Rx(q_hip) @ (t_knee + Rx(q_knee) @ t_toe))
R0 is the abduction joint's fixed rotation (rpy 1.57079, 0, 1.57079: below the hip the link
frames are x lateral, y up, z forward), sigma = -1 for the right legs (axis 0 0 -1) and +1 for
the left legs. Computing this in closed form is several times faster than
`pybullet.getLinkStates` + `calculateJacobian` for four toes.
"""

from __future__ import annotations

import math

import numba
import numpy as np

NUM_LEGS = 4
LEG_NAMES = ("FR", "FL", "RR", "RL")

# Abduction joint origins in the base frame (URDF joint origins).
HIP_ORIGINS_BASE = np.array(
    [
        [0.199095, -0.0817145, -0.03],
        [0.199095, 0.0817145, -0.03],
        [-0.238195, -0.0817145, -0.03],
        [-0.238195, 0.0817145, -0.03],
    ]
)
# Abduction axis sign: the right legs' axis is -z in the hip frame.
ABDUCTION_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])
# Hip (thigh) joint offset along hip-frame x, and knee joint offset in the upper-leg frame.
HIP_OFFSETS_HIP = np.array(
    [[-0.053565, 0.0, 0.0], [0.055855, 0.0, 0.0], [-0.053565, 0.0, 0.0], [0.055855, 0.0, 0.0]]
)
KNEE_OFFSETS_HIP = np.array(
    [
        [0.02069, -0.20833, -0.1422],
        [-0.02069, -0.20833, -0.1422],
        [0.02069, -0.20833, -0.1422],
        [-0.02069, -0.20833, -0.1422],
    ]
)
TOE_OFFSET_HIP = np.array([0.0, -0.25, -0.022])


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


# The URDF writes 1.57079, not pi/2; keep its exact value so FK matches PyBullet to 1e-9.
ROT_BASE_FROM_HIP = _rpy_matrix(1.57079, 0.0, 1.57079)


# Constants of the per-leg closed form below, compiled by numba: on arrays this small a
# compiled loop beats both numpy's per-call overhead and Python floats (measured side by side
# on the loaded Xeon: FK and Jacobians of four legs 75 us in Python floats against 12 us
# compiled, most of it the call itself; the controller's two-step IK 155 us against 16 us).
_R = ROT_BASE_FROM_HIP.copy()
_HIP_ORIGINS = HIP_ORIGINS_BASE.copy()
_SIGNS = ABDUCTION_SIGN.copy()
_HIP_X = HIP_OFFSETS_HIP[:, 0].copy()
_KNEE = KNEE_OFFSETS_HIP.copy()
_TOE_Y = float(TOE_OFFSET_HIP[1])
_TOE_Z = float(TOE_OFFSET_HIP[2])


@numba.njit(cache=True, nogil=True)
def _leg(q0: float, q1: float, q2: float, leg: int, position, jac) -> None:
    """Toe position (base frame) of one leg into position (3,) and its Jacobian (3, 3) in the
    base frame (columns: the joints) into jac."""
    sign = _SIGNS[leg]
    c0, sin0 = math.cos(q0), math.sin(q0)
    s0 = sign * sin0
    c1, s1 = math.cos(q1), math.sin(q1)
    c2, s2 = math.cos(q2), math.sin(q2)
    kx, ky, kz = _KNEE[leg, 0], _KNEE[leg, 1], _KNEE[leg, 2]
    ty, tz = _TOE_Y, _TOE_Z
    # Knee: p = t_knee + Rx(q2) t_toe; hip: v = t_hip + Rx(q1) p; abduction: w = Rz(sign q0) v.
    py = ky + ty * c2 - tz * s2
    pz = kz + ty * s2 + tz * c2
    vx = _HIP_X[leg] + kx
    vy = c1 * py - s1 * pz
    vz = s1 * py + c1 * pz
    w0, w1, w2 = c0 * vx - s0 * vy, s0 * vx + c0 * vy, vz
    for i in range(3):
        position[i] = _HIP_ORIGINS[leg, i] + _R[i, 0] * w0 + _R[i, 1] * w1 + _R[i, 2] * w2
    a0 = (-sin0 * vx - sign * c0 * vy, sign * c0 * vx - sin0 * vy, 0.0)
    dvy = -s1 * py - c1 * pz
    dvz = c1 * py - s1 * pz
    a1 = (-s0 * dvy, c0 * dvy, dvz)
    dpy = -ty * s2 - tz * c2
    dpz = ty * c2 - tz * s2
    dvy = c1 * dpy - s1 * dpz
    dvz = s1 * dpy + c1 * dpz
    a2 = (-s0 * dvy, c0 * dvy, dvz)
    for i in range(3):
        ra, rb, rc = _R[i, 0], _R[i, 1], _R[i, 2]
        jac[i, 0] = ra * a0[0] + rb * a0[1] + rc * a0[2]
        jac[i, 1] = ra * a1[0] + rb * a1[1] + rc * a1[2]
        jac[i, 2] = ra * a2[0] + rb * a2[1] + rc * a2[2]


@numba.njit(cache=True, nogil=True)
def _all_legs(q12, positions, jacobians) -> None:
    for leg in range(NUM_LEGS):
        _leg(q12[3 * leg], q12[3 * leg + 1], q12[3 * leg + 2], leg, positions[leg],
             jacobians[leg])


def foot_positions_base(q: np.ndarray) -> np.ndarray:
    """Toe positions (4, 3) in the base frame for URDF joint angles q (4, 3) or (12,)."""
    return foot_positions_and_jacobians_base(q)[0]


def foot_positions_and_jacobians_base(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Toe positions (4, 3) and Jacobians (4, 3, 3) = d foot_base / d q_leg, base frame.

    jac[i, :, j] is the base-frame velocity of toe i per unit rate of joint j of leg i.
    """
    positions = np.empty((NUM_LEGS, 3))
    jacobians = np.empty((NUM_LEGS, 3, 3))
    _all_legs(np.ascontiguousarray(q, dtype=np.float64).reshape(12), positions, jacobians)
    return positions, jacobians


def foot_jacobians_base(q: np.ndarray) -> np.ndarray:
    """Foot Jacobians (4, 3, 3) in the base frame; see `foot_positions_and_jacobians_base`."""
    return foot_positions_and_jacobians_base(q)[1]


@numba.njit(cache=True, nogil=True)
def solve_damped(jac, ex: float, ey: float, ez: float,
                 damping: float) -> tuple[float, float, float]:
    """(J^T J + damping I)^-1 J^T e for one leg's 3x3 J, by the explicit 3x3 inverse."""
    a, b, c = jac[0, 0], jac[0, 1], jac[0, 2]
    d, e, f = jac[1, 0], jac[1, 1], jac[1, 2]
    g, h, i = jac[2, 0], jac[2, 1], jac[2, 2]
    # m = J^T J + damping I (symmetric), r = J^T e
    m00 = a * a + d * d + g * g + damping
    m01 = a * b + d * e + g * h
    m02 = a * c + d * f + g * i
    m11 = b * b + e * e + h * h + damping
    m12 = b * c + e * f + h * i
    m22 = c * c + f * f + i * i + damping
    r0 = a * ex + d * ey + g * ez
    r1 = b * ex + e * ey + h * ez
    r2 = c * ex + f * ey + i * ez
    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    det = m00 * c00 + m01 * c01 + m02 * c02
    return ((c00 * r0 + c01 * r1 + c02 * r2) / det,
            (c01 * r0 + c11 * r1 + c12 * r2) / det,
            (c02 * r0 + c12 * r1 + c22 * r2) / det)


@numba.njit(cache=True, nogil=True)
def _inverse_kinematics(targets, q12, iterations, tolerance_m, damping, first_positions,
                        first_jacobians, have_first, out) -> None:
    position = np.empty(3)
    jac = np.empty((3, 3))
    for leg in range(NUM_LEGS):
        q0, q1, q2 = q12[3 * leg], q12[3 * leg + 1], q12[3 * leg + 2]
        tx, ty, tz = targets[leg, 0], targets[leg, 1], targets[leg, 2]
        for it in range(iterations):
            if it == 0 and have_first:
                position[:] = first_positions[leg]
                jac[:] = first_jacobians[leg]
            else:
                _leg(q0, q1, q2, leg, position, jac)
            ex, ey, ez = tx - position[0], ty - position[1], tz - position[2]
            if max(abs(ex), abs(ey), abs(ez)) < tolerance_m:
                break
            d0, d1, d2 = solve_damped(jac, ex, ey, ez, damping)
            q0 += d0
            q1 += d1
            q2 += d2
        out[3 * leg], out[3 * leg + 1], out[3 * leg + 2] = q0, q1, q2


def leg_inverse_kinematics(
    targets_base: np.ndarray,
    q_initial: np.ndarray,
    iterations: int = 20,
    tolerance_m: float = 1e-6,
    damping: float = 1e-4,
    initial_fk: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """URDF joint angles (4, 3) that put each toe at targets_base (4, 3), base frame.

    Damped Newton iterations from q_initial (the current or previous angles, which keeps the
    knee-backwards branch and converges in 1-3 iterations for a swing foot moving smoothly).
    Targets out of reach give the damped least-squares closest point. `initial_fk`, the
    (positions, jacobians) at q_initial when the caller has them, saves one evaluation.
    """
    q12 = np.ascontiguousarray(q_initial, dtype=np.float64).reshape(12)
    targets = np.ascontiguousarray(targets_base, dtype=np.float64).reshape(NUM_LEGS, 3)
    if initial_fk is None:
        first_positions, first_jacobians = _NO_FK
    else:
        first_positions = np.ascontiguousarray(initial_fk[0], dtype=np.float64)
        first_jacobians = np.ascontiguousarray(initial_fk[1], dtype=np.float64)
    out = np.empty(12)
    _inverse_kinematics(targets, q12, int(iterations), float(tolerance_m), float(damping),
                        first_positions, first_jacobians, initial_fk is not None, out)
    return out.reshape(NUM_LEGS, 3)


def inverse_kinematics_into(
    targets_base: np.ndarray,
    q_initial: np.ndarray,
    iterations: int,
    tolerance_m: float,
    positions_base: np.ndarray,
    jacobians_base: np.ndarray,
    out: np.ndarray,
    damping: float = 1e-4,
) -> None:
    """`leg_inverse_kinematics` with the FK at q_initial given, into out (4, 3), without its
    conversions: all arrays float64 and C-contiguous (targets (4, 3), q_initial (4, 3) or
    (12,), positions (4, 3), jacobians (4, 3, 3))."""
    _inverse_kinematics(targets_base, q_initial.reshape(12), iterations, tolerance_m, damping,
                        positions_base, jacobians_base, True, out.reshape(12))


@numba.njit(cache=True, nogil=True)
def damped_joint_rates(jacobians_base: np.ndarray, foot_velocities_base: np.ndarray,
                       legs: np.ndarray, damping: float, out: np.ndarray) -> None:
    """Joint rates (J^T J + damping I)^-1 J^T v of each leg where `legs` (bool (4,)) is set,
    into its three entries of out (12,); the others are left as they are."""
    for leg in range(NUM_LEGS):
        if legs[leg]:
            v = foot_velocities_base[leg]
            out[3 * leg], out[3 * leg + 1], out[3 * leg + 2] = solve_damped(
                jacobians_base[leg], v[0], v[1], v[2], damping)


_NO_FK = (np.zeros((NUM_LEGS, 3)), np.zeros((NUM_LEGS, 3, 3)))
