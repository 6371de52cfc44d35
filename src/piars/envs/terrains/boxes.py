"""Box-built terrains: the scene that builds a :class:`TerrainLayout` in a physics world and
answers the ground height under a point.

The layout types live in :mod:`piars.envs.terrains.layout` (engine-neutral) and are re-exported
here; each engine builds the boxes (`piars.envs.physics`): static boxes, a floor, and moving
boxes that follow ``centre + axis * amplitude * sin(2 pi f t + phase)`` and carry what stands on
them.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np

from piars.envs.physics.world import PhysicsWorld
from piars.envs.scene import SpawnPose
from piars.envs.terrains.layout import (  # noqa: F401  (re-exported for the generators)
    FLOOR_COLOUR,
    FRICTION,
    MOVING_MASS_KG,
    PLATFORM_COLOUR,
    STONE_COLOURS,
    Box,
    MovingBox,
    Rgba,
    TerrainLayout,
    check_range,
    uniform,
)


class _BoxIndex:
    """Top-surface lookup over many boxes: sorted by centre x, so a query checks a short slice."""

    def __init__(self, boxes: list[Box]) -> None:
        order = sorted(range(len(boxes)), key=lambda i: boxes[i].centre_world_m[0])
        boxes = [boxes[i] for i in order]
        self.cx = np.array([b.centre_world_m[0] for b in boxes], dtype=np.float64)
        self.cy = np.array([b.centre_world_m[1] for b in boxes], dtype=np.float64)
        self.cos = np.cos([b.yaw_rad for b in boxes]).astype(np.float64)
        self.sin = np.sin([b.yaw_rad for b in boxes]).astype(np.float64)
        self.hx = np.array([b.half_extents_m[0] for b in boxes], dtype=np.float64)
        self.hy = np.array([b.half_extents_m[1] for b in boxes], dtype=np.float64)
        self.top = np.array([b.top_m for b in boxes], dtype=np.float64)
        self.reach = float(np.max(np.hypot(self.hx, self.hy))) if boxes else 0.0

    def height(self, x: float, y: float, dx_world: np.ndarray | None = None,
               dy_world: np.ndarray | None = None, dz_world: np.ndarray | None = None) -> float:
        """Highest top under (x, y); the optional per-box offsets move the boxes (platforms)."""
        if self.cx.size == 0:
            return -math.inf
        if dx_world is None:
            return _highest_top(float(x), float(y), self.reach, self.cx, self.cy, self.cos,
                                self.sin, self.hx, self.hy, self.top, False, _NO_OFFSETS,
                                _NO_OFFSETS, _NO_OFFSETS)
        return _highest_top(float(x), float(y), self.reach, self.cx, self.cy, self.cos, self.sin,
                            self.hx, self.hy, self.top, True,
                            np.ascontiguousarray(dx_world, dtype=np.float64),
                            np.ascontiguousarray(dy_world, dtype=np.float64),
                            np.ascontiguousarray(dz_world, dtype=np.float64))


_NO_OFFSETS = np.zeros(0)


@numba.njit(cache=True, nogil=True)
def _highest_top(x: float, y: float, reach: float, cx: np.ndarray, cy: np.ndarray,
                 cos: np.ndarray, sin: np.ndarray, hx: np.ndarray, hy: np.ndarray,
                 top: np.ndarray, moved: bool, dx: np.ndarray, dy: np.ndarray,
                 dz: np.ndarray) -> float:
    """Highest top under (x, y), -inf if none: each box's test in its own frame (the float
    operations of the reference in tests/test_kernel_references.py). Unmoved boxes, sorted
    by centre x, are searched only where their centre lies within ``reach`` of x (bisection);
    ``moved`` boxes, offset by (dx, dy, dz) each, are all tested."""
    first, end = 0, cx.shape[0]
    if not moved:
        lo, hi = 0, cx.shape[0]
        key = x - reach
        while lo < hi:  # first index with cx >= x - reach
            mid = (lo + hi) // 2
            if cx[mid] < key:
                lo = mid + 1
            else:
                hi = mid
        first = lo
        lo, hi = first, cx.shape[0]
        key = x + reach
        while lo < hi:  # first index with cx > x + reach
            mid = (lo + hi) // 2
            if key < cx[mid]:
                hi = mid
            else:
                lo = mid + 1
        end = lo
    best = -math.inf
    for i in range(first, end):
        if moved:
            ex = x - cx[i] - dx[i]
            ey = y - cy[i] - dy[i]
            top_i = top[i] + dz[i]
        else:
            ex = x - cx[i]
            ey = y - cy[i]
            top_i = top[i]
        lx = cos[i] * ex + sin[i] * ey
        ly = -sin[i] * ex + cos[i] * ey
        if abs(lx) <= hx[i] and abs(ly) <= hy[i] and top_i > best:
            best = top_i
    return best


class BoxTerrainScene:
    """A :class:`piars.envs.scene.Scene` built from a layout generator.

    ``generate(rng) -> TerrainLayout`` is called on every ``build``, so every reset gets a new
    terrain drawn from the env's generator.
    """

    def __init__(self, generate: Callable[[np.random.Generator], TerrainLayout]) -> None:
        self._generate = generate
        self.layout: TerrainLayout | None = None
        self._static_index = _BoxIndex([])
        self._moving_index = _BoxIndex([])
        self._time_s = 0.0
        self._motion_axes = np.zeros((0, 3))
        self._motion_amplitudes = np.zeros(0)
        self._motion_omegas = np.zeros(0)
        self._motion_phases = np.zeros(0)

    @property
    def finish_x_m(self) -> float | None:
        return None if self.layout is None else self.layout.finish_x_m

    @property
    def finish_stone(self) -> Box | None:
        return None if self.layout is None else self.layout.finish_stone

    def build(self, world: PhysicsWorld, rng: np.random.Generator) -> SpawnPose:
        layout = self._generate(rng)
        self.build_layout(world, layout)
        x, y = layout.spawn_xy_m
        z = self.ground_height_m(x, y)
        if not np.isfinite(z):
            raise RuntimeError(f"terrain generator put the spawn point over a gap at ({x}, {y})")
        return SpawnPose(position_world=np.array([x, y, z], dtype=np.float64),
                         yaw_rad=float(layout.spawn_yaw_rad))

    def build_layout(self, world: PhysicsWorld, layout: TerrainLayout) -> None:
        """Adds the terrain of a layout to a fresh world and indexes its walkable tops."""
        self.layout = layout
        self._time_s = 0.0
        world.add_terrain(layout)
        floor = layout.floor
        static = [b for b in layout.boxes if b.walkable]
        if layout.floor_is_ground:
            static.append(floor)
        self._static_index = _BoxIndex(static)
        self._moving_index = _BoxIndex([m.box for m in layout.moving])
        # _BoxIndex sorts by x; keep the moving boxes in the same order for their offsets.
        self._moving_order = sorted(range(len(layout.moving)),
                                    key=lambda i: layout.moving[i].box.centre_world_m[0])
        moving = [layout.moving[i] for i in self._moving_order]
        self._motion_axes = np.array([m.axis_world for m in moving]).reshape(-1, 3)
        self._motion_amplitudes = np.array([m.amplitude_m for m in moving])
        self._motion_omegas = np.array([2.0 * math.pi * m.frequency_hz for m in moving])
        self._motion_phases = np.array([m.phase_rad for m in moving])

    def _motion_offsets(self, time_s: float) -> np.ndarray:
        """(N, 3) platform offsets at ``time_s``, in the x-sorted order of the moving index."""
        s = self._motion_amplitudes * np.sin(self._motion_omegas * time_s + self._motion_phases)
        return self._motion_axes * s[:, None]

    def update(self, world: PhysicsWorld, time_s: float) -> None:
        """Keeps the episode time: the platforms' poses for the ground height (the world moves
        the platforms themselves)."""
        self._time_s = time_s

    def ground_height_m(self, x_world: float, y_world: float) -> float:
        """Top surface under a point (platforms at their latest target pose); -inf over a gap."""
        h = self._static_index.height(x_world, y_world)
        if self._motion_axes.shape[0]:
            off = self._motion_offsets(self._time_s)
            h = max(h, self._moving_index.height(x_world, y_world, off[:, 0], off[:, 1],
                                                 off[:, 2]))
        return h
