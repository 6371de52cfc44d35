"""Swing-foot trajectory from lift-off to landing, in the base frame.

The foot moves along the straight line from lift-off to landing with a quintic smooth-step in the
swing phase (zero velocity and acceleration at both ends). Along the world-up direction it rises
on a quintic smooth-step to an apex at phase 0.5, `peak_height_m` above the higher end point, and
descends on another; each half is monotone, so the apex is the highest point exactly, and the
path is C2 (the apex joins two curves whose first and second derivatives vanish there).
"""

from __future__ import annotations

import numpy as np


def _smoothstep(x: float) -> tuple[float, float]:
    """Quintic 10x^3 - 15x^4 + 6x^5 and its derivative on [0, 1]."""
    x2 = x * x
    return x2 * x * (10.0 + x * (-15.0 + 6.0 * x)), 30.0 * x2 * (1.0 - x) ** 2


def _profile(
    phase: float, liftoff: np.ndarray, landing: np.ndarray, peak_height_m: float, up: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position and d(position)/d(phase)."""
    phase = min(max(float(phase), 0.0), 1.0)
    p0 = np.asarray(liftoff, dtype=np.float64)
    p1 = np.asarray(landing, dtype=np.float64)
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    delta = p1 - p0
    h0 = float(u @ p0)
    h1 = float(u @ p1)
    apex = max(h0, h1) + peak_height_m
    s, ds = _smoothstep(phase)
    if phase < 0.5:
        v, dv = _smoothstep(2.0 * phase)
        height = h0 + (apex - h0) * v
        dheight = 2.0 * (apex - h0) * dv
    else:
        v, dv = _smoothstep(2.0 * phase - 1.0)
        height = apex + (h1 - apex) * v
        dheight = 2.0 * (h1 - apex) * dv
    # Straight-line interpolation, with its component along u replaced by the height profile.
    line = p0 + s * delta
    line_height = h0 + s * (h1 - h0)
    position = line + (height - line_height) * u
    dposition = ds * delta + (dheight - ds * (h1 - h0)) * u
    return position, dposition


def swing_foot_position(
    phase: float,
    liftoff_base: np.ndarray,
    landing_base: np.ndarray,
    peak_height_m: float,
    up_base: np.ndarray,
) -> np.ndarray:
    """Foot target (3,) in the base frame at the normalised swing phase in [0, 1].

    `up_base` is world up expressed in the base frame, R_world_from_base.T @ [0, 0, 1].
    """
    return _profile(phase, liftoff_base, landing_base, peak_height_m, up_base)[0]


def swing_foot_velocity(
    phase: float,
    liftoff_base: np.ndarray,
    landing_base: np.ndarray,
    peak_height_m: float,
    up_base: np.ndarray,
    swing_duration_s: float,
) -> np.ndarray:
    """Foot target velocity (3,) in the base frame, m/s (the phase advances at 1 / duration)."""
    return _profile(phase, liftoff_base, landing_base, peak_height_m, up_base)[1] / float(
        swing_duration_s
    )
