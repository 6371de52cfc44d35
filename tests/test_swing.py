"""Swing-foot trajectory: end points, apex height along world up, smoothness, velocity."""

import numpy as np
import pytest

from piars.envs.control.swing import swing_foot_position, swing_foot_state
from piars.errors import ConfigError

LIFTOFF = np.array([-0.05, -0.12, -0.45])
LANDING = np.array([0.10, -0.11, -0.42])
UP = np.array([0.0, 0.0, 1.0])


def tilted_up(roll: float, pitch: float) -> np.ndarray:
    rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    ry = np.array(
        [[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]]
    )
    rot_world_from_base = ry @ rx
    return rot_world_from_base.T @ np.array([0.0, 0.0, 1.0])


def sample(up: np.ndarray, peak: float = 0.08, n: int = 2001) -> np.ndarray:
    phases = np.linspace(0.0, 1.0, n)
    return np.array([swing_foot_position(p, LIFTOFF, LANDING, peak, up) for p in phases])


def test_end_points() -> None:
    np.testing.assert_allclose(swing_foot_position(0.0, LIFTOFF, LANDING, 0.08, UP), LIFTOFF)
    np.testing.assert_allclose(swing_foot_position(1.0, LIFTOFF, LANDING, 0.08, UP), LANDING)
    # Phases outside [0, 1] hold the end points.
    np.testing.assert_allclose(swing_foot_position(1.3, LIFTOFF, LANDING, 0.08, UP), LANDING)


@pytest.mark.parametrize("roll,pitch", [(0.0, 0.0), (0.1, -0.2), (-0.15, 0.1)])
def test_apex_above_higher_end_along_world_up(roll: float, pitch: float) -> None:
    up = tilted_up(roll, pitch)
    path = sample(up)
    heights = path @ up
    higher = max(LIFTOFF @ up, LANDING @ up)
    assert heights.max() == pytest.approx(higher + 0.08, abs=1e-9)
    assert np.argmax(heights) == 1000  # at phase 0.5
    # Never below the lower end point along up (no scuffing dip).
    assert heights.min() >= min(LIFTOFF @ up, LANDING @ up) - 1e-12


def test_horizontal_motion_is_the_straight_line() -> None:
    up = tilted_up(0.1, 0.05)
    path = sample(up)
    perp = path - np.outer(path @ up, up)
    d = LANDING - LIFTOFF
    d_perp = d - (d @ up) * up
    rel = perp - (LIFTOFF - (LIFTOFF @ up) * up)
    # Every in-plane offset is a multiple of the in-plane lift-off -> landing vector.
    cross = np.cross(rel, d_perp)
    assert np.abs(cross).max() < 1e-12


def test_smooth_and_velocity_matches_finite_difference() -> None:
    duration = 0.2
    phases = np.linspace(0.0, 1.0, 4001)
    pos = np.array([swing_foot_position(p, LIFTOFF, LANDING, 0.08, UP) for p in phases])
    vel = np.array([swing_foot_state(p, LIFTOFF, LANDING, 0.08, UP, duration)[1] for p in phases])
    dt = duration * (phases[1] - phases[0])
    fd = np.gradient(pos, dt, axis=0)
    np.testing.assert_allclose(vel[1:-1], fd[1:-1], atol=2e-3)
    # Zero velocity at lift-off and touch-down; bounded acceleration (no kinks) in between.
    np.testing.assert_allclose(vel[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(vel[-1], 0.0, atol=1e-12)
    acc = np.diff(vel, axis=0) / dt
    assert np.abs(np.diff(acc, axis=0)).max() < 1.0  # acceleration continuous (C2)


def test_peak_height_scales_apex() -> None:
    low = sample(UP, peak=0.05)[:, 2].max()
    high = sample(UP, peak=0.10)[:, 2].max()
    assert high - low == pytest.approx(0.05, abs=1e-9)


def test_horizontal_motion_ends_before_touchdown() -> None:
    up = tilted_up(0.05, -0.1)
    for phase in (0.8, 0.9, 0.97):
        p = swing_foot_position(phase, LIFTOFF, LANDING, 0.08, up, horizontal_end_phase=0.8)
        d = p - LANDING
        # Only the component along world up is left: the foot comes straight down.
        np.testing.assert_allclose(d - (d @ up) * up, 0.0, atol=1e-12)
        assert d @ up > 0.0
    # With the default end phase 1 the in-plane motion lasts the whole swing.
    p = swing_foot_position(0.9, LIFTOFF, LANDING, 0.08, UP)
    assert abs(p[0] - LANDING[0]) > 1e-4
    with pytest.raises(ConfigError):
        swing_foot_position(0.5, LIFTOFF, LANDING, 0.08, UP, horizontal_end_phase=0.0)
