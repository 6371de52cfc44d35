"""What a foothold planner may know of the ground: all of it, or what the cameras see now.

Both views answer ``heights_m(x, y)`` for arrays of world points: the walkable surface height
there, or -inf over a gap (the scene's ``ground_height_m``).

- :class:`TrueTerrain` is the scene itself (the oracle's privilege).
- :class:`VisibleTerrain` is the part of it that the current depth frames show: a point is seen
  when some camera's ray through it (the ray of the pixel it projects to) reaches it unblocked,
  within the camera's range. Elsewhere the ground is assumed at ``assumed_height_m`` (the height
  the stance feet stand on). The sensor-limited oracle plans on it, so that what it crosses says
  what a policy that sees these frames, and keeps no earlier one, could cross.

The visibility test: for the pixel a point projects to, the pixel's ray meets the horizontal
plane at the point's height at planar depth t; the point is seen when the rendered depth of that
pixel is not shorter than t (less a tolerance), i.e. nothing stands in front of it. A point over
a gap is tested at the assumed height: the cameras "see the gap" where their rays pass through
the level a stone would have and hit nothing there. Rays are those of the rendered frame (before
sensor noise), at the robot's actual pose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from piars.envs.physics.world import DepthView

# A ray that reaches a surface within this of the plane crossing counts as reaching it: the
# renderers return float32 depth (and PyBullet's depth buffer is quantised to about 1e-4 of the
# range), and a point on a top face is hit by its own ray exactly at the crossing.
SEEN_DEPTH_TOLERANCE_M = 0.01


class Terrain(Protocol):
    layout: object  # the scene's layout: a fixed terrain's profile is cached per layout
    fixed: bool  # whether the answers stay the same for the whole episode

    def heights_m(self, x_world: np.ndarray, y_world: np.ndarray) -> np.ndarray:
        """Surface height under each point (same shape as x), -inf over a gap."""
        ...


def scene_heights_m(scene, x_world: np.ndarray, y_world: np.ndarray) -> np.ndarray:
    """The scene's ``ground_height_m`` at each point (its compiled lookup, point by point)."""
    x = np.asarray(x_world, dtype=np.float64)
    y = np.asarray(y_world, dtype=np.float64)
    lookup = scene.ground_height_m
    return np.fromiter((lookup(float(a), float(b)) for a, b in zip(x.ravel(), y.ravel(),
                                                                 strict=True)),
                       dtype=np.float64, count=x.size).reshape(x.shape)


class TrueTerrain:
    """The whole scene, as it is."""

    fixed = True

    def __init__(self, scene) -> None:
        self.scene = scene
        self.layout = getattr(scene, "layout", None)
        self.finish_x_m = getattr(scene, "finish_x_m", None)

    def heights_m(self, x_world: np.ndarray, y_world: np.ndarray) -> np.ndarray:
        return scene_heights_m(self.scene, x_world, y_world)


class DepthFrame:
    """One rendered planar-depth frame and the view it was rendered from."""

    def __init__(self, view: DepthView, depth_m: np.ndarray, range_far_m: float) -> None:
        self.view = view
        self.depth_m = np.asarray(depth_m, dtype=np.float64)
        if self.depth_m.shape != (view.height_px, view.width_px):
            raise ValueError(f"DepthFrame: depth shape {self.depth_m.shape} does not match the "
                             f"view's {view.height_px}x{view.width_px}")
        self.range_far_m = float(range_far_m)
        forward = np.asarray(view.forward_world, dtype=np.float64)
        up = np.asarray(view.up_world, dtype=np.float64)
        self._eye = np.asarray(view.eye_world, dtype=np.float64)
        self._axes = np.stack([np.cross(forward, up), up, forward])  # right, up, forward
        self._tan_x = math.tan(math.radians(view.horizontal_fov_deg) / 2.0)
        self._tan_y = math.tan(math.radians(view.vertical_fov_deg) / 2.0)

    def sees(self, points_world: np.ndarray) -> np.ndarray:
        """(N,) bool: whether each (N, 3) point on a horizontal surface is in view, unblocked."""
        view = self.view
        q = np.asarray(points_world, dtype=np.float64) - self._eye
        camera = q @ self._axes.T  # (N, 3): right, up, forward
        depth = camera[:, 2]
        ahead = depth > 1e-6
        safe_depth = np.where(ahead, depth, 1.0)
        u = camera[:, 0] / safe_depth
        v = camera[:, 1] / safe_depth
        # The pixel each point falls in (pixel centres as the renderers cast them: columns
        # left to right, rows top to bottom).
        col = np.floor((u / self._tan_x + 1.0) * 0.5 * view.width_px)
        row = np.floor((1.0 - v / self._tan_y) * 0.5 * view.height_px)
        inside = ahead & (col >= 0) & (col < view.width_px) & (row >= 0) & (row < view.height_px)
        col = np.where(inside, col, 0).astype(np.intp)
        row = np.where(inside, row, 0).astype(np.intp)
        # That pixel's ray, scaled to unit forward component (its parameter is planar depth).
        u_pixel = (2.0 * (col + 0.5) / view.width_px - 1.0) * self._tan_x
        v_pixel = (1.0 - 2.0 * (row + 0.5) / view.height_px) * self._tan_y
        ray_z = u_pixel * self._axes[0, 2] + v_pixel * self._axes[1, 2] + self._axes[2, 2]
        descending = ray_z < -1e-9
        t_plane = np.where(descending, q[:, 2] / np.where(descending, ray_z, -1.0), np.inf)
        rendered = self.depth_m[row, col]
        return (inside & descending & (t_plane >= view.near_m) & (t_plane <= self.range_far_m)
                & (rendered >= t_plane - SEEN_DEPTH_TOLERANCE_M))


class VisibleTerrain:
    """The scene where the current frames see it; ``assumed_height_m`` everywhere else."""

    fixed = False

    def __init__(self, scene, frames: Sequence[DepthFrame], assumed_height_m: float) -> None:
        self.scene = scene
        self.layout = getattr(scene, "layout", None)
        self.frames = tuple(frames)
        self.assumed_height_m = float(assumed_height_m)

    def seen(self, x_world: np.ndarray, y_world: np.ndarray) -> np.ndarray:
        """Whether each point's surface (or, over a gap, the assumed level) is in view."""
        return self._seen_and_true(x_world, y_world)[0]

    def _seen_and_true(self, x_world, y_world) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x_world, dtype=np.float64).ravel()
        y = np.asarray(y_world, dtype=np.float64).ravel()
        true = scene_heights_m(self.scene, x, y)
        z = np.where(np.isfinite(true), true, self.assumed_height_m)
        points = np.stack([x, y, z], axis=1)
        seen = np.zeros(x.size, dtype=bool)
        for frame in self.frames:
            seen |= frame.sees(points)
        shape = np.shape(x_world)
        return seen.reshape(shape), true.reshape(shape)

    def heights_m(self, x_world: np.ndarray, y_world: np.ndarray) -> np.ndarray:
        seen, true = self._seen_and_true(x_world, y_world)
        return np.where(seen, true, self.assumed_height_m)
