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


# Plain-float copies for the per-leg closed form below: on arrays this small, Python floats
# beat numpy's per-call overhead by about 3x (measured 43 us against 140 us for FK + Jacobians).
_R = ROT_BASE_FROM_HIP.tolist()
_HIP_ORIGINS = HIP_ORIGINS_BASE.tolist()
_SIGNS = ABDUCTION_SIGN.tolist()
_HIP_X = HIP_OFFSETS_HIP[:, 0].tolist()
_KNEE = KNEE_OFFSETS_HIP.tolist()
_TOE_Y = float(TOE_OFFSET_HIP[1])
_TOE_Z = float(TOE_OFFSET_HIP[2])


def _leg(q0: float, q1: float, q2: float, leg: int, with_jacobian: bool):
    """Toe position (base frame) and, optionally, the 3 Jacobian columns in the hip frame."""
    cos, sin = math.cos, math.sin
    sign = _SIGNS[leg]
    c0, sin0 = cos(q0), sin(q0)
    s0 = sign * sin0
    c1, s1 = cos(q1), sin(q1)
    c2, s2 = cos(q2), sin(q2)
    kx, ky, kz = _KNEE[leg]
    ty, tz = _TOE_Y, _TOE_Z
    # Knee: p = t_knee + Rx(q2) t_toe; hip: v = t_hip + Rx(q1) p; abduction: w = Rz(sign q0) v.
    py = ky + ty * c2 - tz * s2
    pz = kz + ty * s2 + tz * c2
    vx = _HIP_X[leg] + kx
    vy = c1 * py - s1 * pz
    vz = s1 * py + c1 * pz
    w = (c0 * vx - s0 * vy, s0 * vx + c0 * vy, vz)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = _R
    o = _HIP_ORIGINS[leg]
    position = (o[0] + r00 * w[0] + r01 * w[1] + r02 * w[2],
                o[1] + r10 * w[0] + r11 * w[1] + r12 * w[2],
                o[2] + r20 * w[0] + r21 * w[1] + r22 * w[2])
    if not with_jacobian:
        return position, None
    a0 = (-sin0 * vx - sign * c0 * vy, sign * c0 * vx - sin0 * vy, 0.0)
    dvy = -s1 * py - c1 * pz
    dvz = c1 * py - s1 * pz
    a1 = (-s0 * dvy, c0 * dvy, dvz)
    dpy = -ty * s2 - tz * c2
    dpz = ty * c2 - tz * s2
    dvy = c1 * dpy - s1 * dpz
    dvz = s1 * dpy + c1 * dpz
    a2 = (-s0 * dvy, c0 * dvy, dvz)
    jac = [(ra * a0[0] + rb * a0[1] + rc * a0[2], ra * a1[0] + rb * a1[1] + rc * a1[2],
            ra * a2[0] + rb * a2[1] + rc * a2[2]) for ra, rb, rc in _R]
    return position, jac


def foot_positions_base(q: np.ndarray) -> np.ndarray:
    """Toe positions (4, 3) in the base frame for URDF joint angles q (4, 3) or (12,)."""
    ql = np.reshape(q, 12).tolist()
    return np.array([_leg(ql[3 * i], ql[3 * i + 1], ql[3 * i + 2], i, False)[0]
                     for i in range(NUM_LEGS)])


def foot_positions_and_jacobians_base(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Toe positions (4, 3) and Jacobians (4, 3, 3) = d foot_base / d q_leg, base frame.

    jac[i, :, j] is the base-frame velocity of toe i per unit rate of joint j of leg i.
    """
    ql = np.reshape(q, 12).tolist()
    legs = [_leg(ql[3 * i], ql[3 * i + 1], ql[3 * i + 2], i, True) for i in range(NUM_LEGS)]
    return np.array([p for p, _ in legs]), np.array([j for _, j in legs])


def foot_jacobians_base(q: np.ndarray) -> np.ndarray:
    """Foot Jacobians (4, 3, 3) in the base frame; see `foot_positions_and_jacobians_base`."""
    return foot_positions_and_jacobians_base(q)[1]


def _solve_damped(jac, error, damping: float) -> tuple[float, float, float]:
    """(J^T J + damping I)^-1 J^T e for one leg's 3x3 J, by the explicit 3x3 inverse."""
    (a, b, c), (d, e, f), (g, h, i) = jac
    # m = J^T J + damping I (symmetric), r = J^T e
    m00 = a * a + d * d + g * g + damping
    m01 = a * b + d * e + g * h
    m02 = a * c + d * f + g * i
    m11 = b * b + e * e + h * h + damping
    m12 = b * c + e * f + h * i
    m22 = c * c + f * f + i * i + damping
    ex, ey, ez = error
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
    q = np.reshape(q_initial, 12).tolist()
    targets = np.reshape(targets_base, (NUM_LEGS, 3)).tolist()
    if initial_fk is not None:
        first = list(zip(initial_fk[0].tolist(), initial_fk[1].tolist(), strict=True))
    for leg in range(NUM_LEGS):
        q0, q1, q2 = q[3 * leg: 3 * leg + 3]
        tx, ty, tz = targets[leg]
        for it in range(iterations):
            if it == 0 and initial_fk is not None:
                position, jac = first[leg]
            else:
                position, jac = _leg(q0, q1, q2, leg, True)
            error = (tx - position[0], ty - position[1], tz - position[2])
            if max(abs(error[0]), abs(error[1]), abs(error[2])) < tolerance_m:
                break
            d0, d1, d2 = _solve_damped(jac, error, damping)
            q0 += d0
            q1 += d1
            q2 += d2
        q[3 * leg: 3 * leg + 3] = (q0, q1, q2)
    return np.reshape(np.array(q), (NUM_LEGS, 3))
