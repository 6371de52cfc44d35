"""What a foothold planner may know of the ground: all of it, or what the cameras see now.

Both views answer ``heights_m(x, y)`` for arrays of world points: the walkable surface height
there, or -inf over a gap (the scene's ``ground_height_m``).

- :class:`TrueTerrain` is the scene itself (the oracle's privilege).
- :class:`VisibleTerrain` is the part of it that the current depth frames show: a point is seen
  when some camera's ray through it (the ray of the pixel it projects to) reaches it unblocked,
  within the camera's range. Elsewhere the ground is assumed at ``assumed_height_m`` (the height
  the stance feet stand on). The sensor-limited oracle plans on it, so that what it crosses says
  what a policy that sees these frames, and keeps no earlier one, could cross.
- :class:`DepthImageTerrain` knows only what the policy's own images say: the 24x32 images of
  the depth pipeline, each pixel back-projected to one point of ground. Where
  :class:`VisibleTerrain` reads the true height of any seen point, this one reads the height of
  the nearest pixel's point, so an edge is placed no better than a pixel's footprint and a pixel
  that straddles an edge (the pipeline averages 2x2 rendered pixels) gives a height between the
  two surfaces. The image-limited oracle plans on it: what it crosses says what the images'
  resolution allows.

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
from dataclasses import replace
from typing import Protocol

import numpy as np
from scipy.spatial import cKDTree

from piars.envs.depth import DepthRange, process_depth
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

    def pixel_rays_world(self) -> np.ndarray:
        """(H*W, 3) the ray through each pixel's centre, scaled to unit forward component (so
        that eye + planar depth x ray is the pixel's point), rows top to bottom."""
        view = self.view
        u = (2.0 * (np.arange(view.width_px) + 0.5) / view.width_px - 1.0) * self._tan_x
        v = (1.0 - 2.0 * (np.arange(view.height_px) + 0.5) / view.height_px) * self._tan_y
        uu, vv = np.meshgrid(u, v)  # (H, W)
        return (uu.reshape(-1, 1) * self._axes[0] + vv.reshape(-1, 1) * self._axes[1]
                + self._axes[2])

    @property
    def eye_world(self) -> np.ndarray:
        return self._eye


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


def policy_image_frame(view: DepthView, raw_depth_m: np.ndarray, depth_range: DepthRange
                       ) -> DepthFrame:
    """The frame the policy sees: a rendered frame through the depth pipeline (clip, in-paint,
    area down-sample to 24x32), with the view's resolution set to the image's. Down-sampling by
    an integer factor keeps each output pixel's centre ray the centre of its block."""
    image = process_depth(raw_depth_m, depth_range)
    small = replace(view, width_px=image.shape[1], height_px=image.shape[0])
    return DepthFrame(small, image, depth_range.far_m)


class DepthImageTerrain:
    """The ground as the policy's images give it, and nothing more.

    Every pixel of every frame becomes one sample: its point (the eye plus planar depth times
    its centre ray). A point more than ``gap_drop_m`` below the stance level is a ray that fell
    through a gap: the sample is a gap (-inf) where the ray crossed the stance level. A point
    more than ``gap_drop_m`` above it is nothing a foot stands on: no sample. A pixel at the
    range limit saw nothing: no sample. A query reads the sample nearest in (x, y) if it lies
    within that sample's reach (``reach`` times the spacing between neighbouring pixels' rays
    where they cross the stance level, 1.5-2.5 cm where the -v1 cameras see the front feet land,
    more farther out: 0.75 covers the pixel's own footprint, more fills holes from the nearest
    pixel as a network would interpolate), else ``assumed_height_m`` (unseen). ``gap_drop_m``
    = 0.1 m separates the courses' stones (within 7 cm of each other) from the floor under the
    gaps (13-20 cm below any stone).
    """

    fixed = False

    def __init__(self, frames: Sequence[DepthFrame], assumed_height_m: float,
                 reach: float = 0.75, gap_drop_m: float = 0.1, layout=None) -> None:
        if not reach > 0.0 or not gap_drop_m > 0.0:
            raise ValueError(f"DepthImageTerrain: reach and gap_drop_m must be > 0, got {reach}, "
                             f"{gap_drop_m}")
        self.layout = layout
        self.assumed_height_m = float(assumed_height_m)
        xy, z, radius = [], [], []
        for frame in frames:
            rays = frame.pixel_rays_world()
            eye = frame.eye_world
            depth = frame.depth_m.reshape(-1)
            points = eye + depth[:, None] * rays
            # where each pixel's ray crosses the stance level (rays that never do: no footprint)
            descending = rays[:, 2] < -1e-9
            t_level = np.where(descending, (self.assumed_height_m - eye[2])
                               / np.where(descending, rays[:, 2], -1.0), np.nan)
            crossing = eye[:2] + t_level[:, None] * rays[:, :2]
            footprint = reach * _neighbour_spacing(crossing, frame.depth_m.shape)
            returned = (depth < frame.range_far_m - 1e-4) & np.isfinite(footprint)
            fell = returned & (points[:, 2] < self.assumed_height_m - gap_drop_m)
            surface = returned & ~fell & (points[:, 2] <= self.assumed_height_m + gap_drop_m)
            xy += [points[surface, :2], crossing[fell]]
            z += [points[surface, 2], np.full(int(fell.sum()), -math.inf)]
            radius += [footprint[surface], footprint[fell]]
        self.samples_xy = np.concatenate(xy) if xy else np.zeros((0, 2))
        self.samples_z = np.concatenate(z) if z else np.zeros(0)
        self.samples_radius_m = np.concatenate(radius) if radius else np.zeros(0)
        self._tree = cKDTree(self.samples_xy) if self.samples_z.size else None

    def _nearest(self, x_world, y_world) -> tuple[np.ndarray, np.ndarray, tuple]:
        """(found, index) of each point's nearest sample, flat, and the points' shape."""
        x = np.asarray(x_world, dtype=np.float64)
        y = np.asarray(y_world, dtype=np.float64)
        if self._tree is None:
            return np.zeros(x.size, dtype=bool), np.zeros(x.size, dtype=np.intp), x.shape
        distance, index = self._tree.query(np.stack([x.ravel(), y.ravel()], axis=1))
        index = np.minimum(index, self.samples_z.size - 1)  # (inf distance: index = n)
        return distance <= self.samples_radius_m[index], index, x.shape

    def seen(self, x_world: np.ndarray, y_world: np.ndarray) -> np.ndarray:
        """Whether some pixel's footprint covers each point."""
        found, _, shape = self._nearest(x_world, y_world)
        return found.reshape(shape)

    def heights_m(self, x_world: np.ndarray, y_world: np.ndarray) -> np.ndarray:
        found, index, shape = self._nearest(x_world, y_world)
        heights = np.full(found.size, self.assumed_height_m)
        heights[found] = self.samples_z[index[found]]
        return heights.reshape(shape)


def _neighbour_spacing(points_xy: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H*W,) the larger of the distances to the next pixel's point along a row and along a
    column (the last row and column use the previous one's); NaN where a point is NaN."""
    grid = points_xy.reshape(shape[0], shape[1], 2)
    along_rows = np.linalg.norm(np.diff(grid, axis=0), axis=2)  # (H-1, W)
    along_cols = np.linalg.norm(np.diff(grid, axis=1), axis=2)  # (H, W-1)
    rows = np.concatenate([along_rows, along_rows[-1:]], axis=0)
    cols = np.concatenate([along_cols, along_cols[:, -1:]], axis=1)
    return np.maximum(rows, cols).reshape(-1)
