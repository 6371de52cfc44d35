"""Swing-foot trajectory from lift-off to landing, in the base frame.

Across the world-up direction the foot moves along the straight line from lift-off to landing on
a quintic smooth-step that ends at `horizontal_end_phase` (default 1, the whole swing). An end
phase below 1 (say 0.8) puts the foot above its target before it comes down, so a foot lagging
its target under PD control still lands on it. Along
world up it rises on a quintic smooth-step to an apex at phase 0.5, `peak_height_m` above the
higher end point, and descends on another until phase 1; each half is monotone, so the apex is
the highest point exactly. Every piece has zero velocity and acceleration at its ends, so the path
is C2.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from piars.errors import ConfigError


@numba.njit(cache=True, nogil=True)
def _smoothstep(x: float) -> tuple[float, float]:
    """Quintic 10x^3 - 15x^4 + 6x^5 and its derivative on [0, 1]."""
    x2 = x * x
    return x2 * x * (10.0 + x * (-15.0 + 6.0 * x)), 30.0 * x2 * (1.0 - x) ** 2


@numba.njit(cache=True, nogil=True)
def _profile(
    phase: float,
    liftoff: np.ndarray,
    landing: np.ndarray,
    peak_height_m: float,
    up: np.ndarray,
    horizontal_end_phase: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Position and d(position)/d(phase); compiled, since the controller calls it for every
    swing leg at every update."""
    phase = min(max(phase, 0.0), 1.0)
    x0, y0, z0 = liftoff[0], liftoff[1], liftoff[2]
    x1, y1, z1 = landing[0], landing[1], landing[2]
    ux, uy, uz = up[0], up[1], up[2]
    norm = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / norm, uy / norm, uz / norm
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    h0 = ux * x0 + uy * y0 + uz * z0
    h1 = ux * x1 + uy * y1 + uz * z1
    apex = max(h0, h1) + peak_height_m
    s, ds = _smoothstep(min(phase / horizontal_end_phase, 1.0))
    ds /= horizontal_end_phase
    if phase < 0.5:
        v, dv = _smoothstep(2.0 * phase)
        height = h0 + (apex - h0) * v
        dheight = 2.0 * (apex - h0) * dv
    else:
        v, dv = _smoothstep(2.0 * phase - 1.0)
        height = apex + (h1 - apex) * v
        dheight = 2.0 * (h1 - apex) * dv
    # Straight-line interpolation, with its component along u replaced by the height profile.
    k = height - (h0 + s * (h1 - h0))
    position = np.array([x0 + s * dx + k * ux, y0 + s * dy + k * uy, z0 + s * dz + k * uz])
    dk = dheight - ds * (h1 - h0)
    dposition = np.array([ds * dx + dk * ux, ds * dy + dk * uy, ds * dz + dk * uz])
    return position, dposition


@numba.njit(cache=True, nogil=True)
def swing_foot_states(
    phases: np.ndarray,
    liftoff_base: np.ndarray,
    landing_base: np.ndarray,
    peak_heights_m: np.ndarray,
    up_base: np.ndarray,
    swing_duration_s: float,
    legs: np.ndarray,
    targets_base: np.ndarray,
    velocities_base: np.ndarray,
) -> None:
    """`swing_foot_state` (horizontal end phase 1) of every leg where `legs` (bool (4,)) is set,
    into rows of targets_base and velocities_base (4, 3); the other rows are left as they are.
    Compiled, for the controller's update."""
    for leg in range(legs.shape[0]):
        if legs[leg]:
            position, d_dphase = _profile(phases[leg], liftoff_base[leg], landing_base[leg],
                                          peak_heights_m[leg], up_base, 1.0)
            for i in range(3):
                targets_base[leg, i] = position[i]
                velocities_base[leg, i] = d_dphase[i] / swing_duration_s


def _checked_profile(phase, liftoff, landing, peak_height_m, up, horizontal_end_phase):
    if not 0.0 < horizontal_end_phase <= 1.0:
        raise ConfigError(f"horizontal_end_phase must lie in (0, 1], got {horizontal_end_phase!r}")
    return _profile(float(phase), np.asarray(liftoff, dtype=np.float64),
                    np.asarray(landing, dtype=np.float64), float(peak_height_m),
                    np.asarray(up, dtype=np.float64), float(horizontal_end_phase))


def swing_foot_state(
    phase: float,
    liftoff_base: np.ndarray,
    landing_base: np.ndarray,
    peak_height_m: float,
    up_base: np.ndarray,
    swing_duration_s: float,
    horizontal_end_phase: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Foot target (3,) and its velocity (3,) in the base frame, m/s, from one evaluation of the
    profile (the phase advances at 1 / swing_duration_s); see `swing_foot_position`."""
    position, d_dphase = _checked_profile(
        phase, liftoff_base, landing_base, peak_height_m, up_base, horizontal_end_phase
    )
    return position, d_dphase / float(swing_duration_s)


def swing_foot_position(
    phase: float,
    liftoff_base: np.ndarray,
    landing_base: np.ndarray,
    peak_height_m: float,
    up_base: np.ndarray,
    horizontal_end_phase: float = 1.0,
) -> np.ndarray:
    """Foot target (3,) in the base frame at the normalised swing phase in [0, 1].

    `up_base` is world up expressed in the base frame, R_world_from_base.T @ [0, 0, 1].
    """
    return _checked_profile(
        phase, liftoff_base, landing_base, peak_height_m, up_base, horizontal_end_phase
    )[0]

