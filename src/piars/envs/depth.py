"""The depth pipeline shared by the simulator and the real robot: clip to the camera's range,
in-paint missing pixels, area down-sample to 24x32.

One function, :func:`process_depth`, turns any raw depth frame in metres (a simulated render at
64x48 or a real 640x480 RealSense frame; 0 or NaN marks a missing pixel) into the policy's 24x32
image: clip to the camera range, fill missing pixels with Navier-Stokes in-painting of radius 1
(OpenCV's ``cv2.INPAINT_NS``, computed by `piars.envs.inpaint.inpaint_ns`, which gives the same
values faster), then down-sample to 32x24 with ``cv2.INTER_AREA``.

The simulator adds sensor noise first with :func:`add_sensor_noise` (missing pixels and a
depth-dependent error), so that the in-painting sees the kind of holes a real sensor makes.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba
import numpy as np

from piars.envs.inpaint import inpaint_holes, list_holes, workspace_for
from piars.errors import ConfigError

OUTPUT_HEIGHT_PX = 24
OUTPUT_WIDTH_PX = 32
INPAINT_RADIUS_PX = 1


@dataclass(frozen=True)
class DepthRange:
    """The valid range of a camera; readings outside it are clipped (far) or missing (near)."""

    near_m: float
    far_m: float

    def __post_init__(self) -> None:
        if not (0.0 < self.near_m < self.far_m) or not np.isfinite(self.far_m):
            raise ConfigError(
                f"DepthRange: need 0 < near_m < far_m < inf, got near_m={self.near_m}, "
                f"far_m={self.far_m}")


@dataclass(frozen=True)
class DepthNoiseParams:
    """Sensor-noise model for simulated depth.

    The error of a stereo camera grows with the square of the depth (the disparity error is
    roughly constant), so the standard deviation is ``std_base_m + std_quadratic_per_m *
    depth**2``. Missing pixels come from three sources: random dropout, dropout on depth edges
    (stereo matching fails on occlusion boundaries), and returns beyond the far range.
    """

    std_base_m: float = 0.002
    std_quadratic_per_m: float = 0.005
    dropout_probability: float = 0.01
    edge_threshold_m: float = 0.05
    edge_dropout_probability: float = 0.3
    far_dropout: bool = True
    enabled: bool = True

    def __post_init__(self) -> None:
        for name in ("std_base_m", "std_quadratic_per_m", "edge_threshold_m"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(
                    f"DepthNoiseParams.{name}: must be >= 0, got {getattr(self, name)}")
        for name in ("dropout_probability", "edge_dropout_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(
                    f"DepthNoiseParams.{name}: must be in [0, 1], got {getattr(self, name)}")


NO_NOISE = DepthNoiseParams(enabled=False)


def add_sensor_noise(depth_m: np.ndarray, rng: np.random.Generator,
                     params: DepthNoiseParams, depth_range: DepthRange | None = None
                     ) -> np.ndarray:
    """Returns a noisy float32 copy of a clean depth frame; missing pixels are set to 0.

    ``depth_range`` (optional) enables the far dropout: returns beyond ``far_m`` go missing, as on
    a RealSense, which reports 0 where it has no valid match.
    """
    depth = np.array(depth_m, dtype=np.float32, copy=True)
    if depth.ndim != 2:
        raise ConfigError(f"add_sensor_noise: depth_m must be 2-d (H, W), got shape {depth.shape}")
    if not params.enabled:
        return depth
    height, width = depth.shape
    # The random draws stay here, in their order, shapes and dtypes: the stream is unchanged.
    normal = rng.standard_normal((height, width), dtype=np.float32)
    dropout_u = rng.random((height, width), dtype=np.float32)
    edges = params.edge_dropout_probability > 0.0
    edge_u = rng.random((height, width), dtype=np.float32) if edges else dropout_u
    source = np.asarray(depth_m)
    far = params.far_dropout and depth_range is not None
    # numpy's weak Python floats: the limits in float32, the edge threshold in the source dtype
    f32 = np.float32
    far_m = f32(depth_range.far_m) if far else f32(np.inf)
    if source.dtype in (np.float32, np.float64):
        _noise_and_dropout(
            depth, np.ascontiguousarray(source), normal, dropout_u, edge_u,
            f32(params.std_base_m), f32(params.std_quadratic_per_m),
            f32(params.dropout_probability), edges, source.dtype.type(params.edge_threshold_m),
            f32(params.edge_dropout_probability), far, far_m)
        return depth
    # other dtypes (integer frames, whose np.diff wraps) keep numpy's own arithmetic
    std_m = (params.std_base_m + params.std_quadratic_per_m * depth * depth).astype(np.float32)
    depth += std_m * normal
    missing = dropout_u < params.dropout_probability
    if edges:
        # A pixel is on an edge when a 4-neighbour differs by more than the threshold.
        edge = np.zeros((height, width), dtype=bool)
        jump_x = np.abs(np.diff(depth_m, axis=1)) > params.edge_threshold_m
        jump_y = np.abs(np.diff(depth_m, axis=0)) > params.edge_threshold_m
        edge[:, 1:] |= jump_x
        edge[:, :-1] |= jump_x
        edge[1:, :] |= jump_y
        edge[:-1, :] |= jump_y
        edge &= edge_u < params.edge_dropout_probability
        missing |= edge
    if far:
        missing |= depth > depth_range.far_m
    depth[missing] = 0.0
    return depth


@numba.njit(cache=True, nogil=True)
def _noise_and_dropout(depth: np.ndarray, source: np.ndarray, normal: np.ndarray,
                       dropout_u: np.ndarray, edge_u: np.ndarray, std_base_m: np.float32,
                       std_quadratic_per_m: np.float32, dropout_p: np.float32, edges: bool,
                       edge_threshold_m: float, edge_p: np.float32, far: bool,
                       far_m: np.float32) -> None:
    """add_sensor_noise's arithmetic in one pass over ``depth`` (the float32 copy of
    ``source``): the depth-dependent error (float32, in the order of the numpy reference in
    tests/test_kernel_references.py), then a pixel goes
    missing (0) on random dropout, on an edge drawn by ``edge_u`` (a 4-neighbour of ``source``
    differs by more than the threshold) or beyond ``far_m``."""
    height, width = depth.shape
    for y in range(height):
        for x in range(width):
            value = depth[y, x]
            std_m = std_base_m + std_quadratic_per_m * value * value
            value = value + std_m * normal[y, x]
            missing = dropout_u[y, x] < dropout_p
            if edges and not missing and edge_u[y, x] < edge_p:
                here = source[y, x]
                on_edge = (
                    (x > 0 and abs(here - source[y, x - 1]) > edge_threshold_m)
                    or (x + 1 < width and abs(source[y, x + 1] - here) > edge_threshold_m)
                    or (y > 0 and abs(here - source[y - 1, x]) > edge_threshold_m)
                    or (y + 1 < height and abs(source[y + 1, x] - here) > edge_threshold_m))
                missing = on_edge
            if far and value > far_m:
                missing = True
            depth[y, x] = np.float32(0.0) if missing else value


def process_depth(raw_depth_m: np.ndarray, depth_range: DepthRange,
                  output_shape: tuple[int, int] = (OUTPUT_HEIGHT_PX, OUTPUT_WIDTH_PX)
                  ) -> np.ndarray:
    """The one pipeline for simulated and real depth: (H, W) metres -> (24, 32) float32 metres.

    Missing pixels (0, negative, NaN or inf) and pixels nearer than ``near_m`` (a RealSense cannot
    measure them) are in-painted; readings beyond ``far_m`` are clipped to it. A frame with no
    valid pixel at all (for example the sky) becomes ``far_m`` everywhere.
    """
    depth = np.asarray(raw_depth_m)
    if depth.ndim != 2 or depth.shape[0] < output_shape[0] or depth.shape[1] < output_shape[1]:
        raise ConfigError(
            f"process_depth: raw_depth_m must be 2-d (H, W) with H >= {output_shape[0]} and "
            f"W >= {output_shape[1]}, got shape {depth.shape}")
    raw = np.ascontiguousarray(depth, dtype=np.float32)  # no copy for a float32 frame
    depth = np.empty(raw.shape, np.float32)  # the caller's frame is not written
    near_m, far_m = np.float32(depth_range.near_m), np.float32(depth_range.far_m)
    work = workspace_for(depth.shape)
    _mark_missing_and_clip(raw, depth, near_m, far_m, work.missing_image)
    holes = list_holes(work.missing, depth.shape[1], work.hole_y, work.hole_x)
    if holes == depth.size:  # nothing to in-paint from (the sky, a covered lens)
        depth.fill(far_m)
    elif holes:
        # (separate compiled calls: numba's cache would not see a change to a kernel of
        # piars.envs.inpaint compiled into a function of this module)
        inpaint_holes(depth, work.hole_y, work.hole_x, holes, INPAINT_RADIUS_PX, work.flags,
                      work.t)
        _clip_holes(depth, work.hole_y, work.hole_x, holes, near_m, far_m)
    if depth.shape != output_shape:
        depth = cv2.resize(depth, (output_shape[1], output_shape[0]),
                           interpolation=cv2.INTER_AREA)
    return depth


@numba.njit(cache=True, nogil=True)
def _mark_missing_and_clip(raw: np.ndarray, depth: np.ndarray, near_m: np.float32,
                           far_m: np.float32, missing: np.ndarray) -> None:
    """One pass from ``raw`` to ``depth`` (C-contiguous, same shape): mark the missing pixels
    (NaN, +-inf, below ``near_m``) in ``missing`` and write them as 0 (the in-painting must not
    see NaN), clip the rest to ``far_m``.

    Written without a branch on the pixel, so that it compiles to vector instructions. Float32
    comparisons with float32 limits, as numpy's with Python-float limits.
    """
    source = raw.ravel()
    flat = depth.ravel()
    flat_missing = missing.ravel()
    zero = np.float32(0.0)
    for pixel in range(flat.size):
        value = source[pixel]
        valid = (value >= near_m) & (value < np.inf)
        flat_missing[pixel] = not valid
        flat[pixel] = min(value, far_m) if valid else zero


@numba.njit(cache=True, nogil=True)
def _clip_holes(depth: np.ndarray, hole_y: np.ndarray, hole_x: np.ndarray, holes: int,
                near_m: np.float32, far_m: np.float32) -> None:
    # NS interpolates within the range of its boundary values; the clip is a guard
    for h in range(holes):
        y, x = hole_y[h], hole_x[h]
        depth[y, x] = min(max(depth[y, x], near_m), far_m)


def warm_up_inpainting() -> None:
    """Compile (or load from numba's cache) the in-painting kernels before a real-time loop.

    The first in-painting in a process otherwise pays numba's compilation (seconds, or about a
    tenth of a second from the cache) inside the first control step.
    """
    frame = np.full((16, 16), 1.0, dtype=np.float32)
    frame[8, 8] = frame[0, 0] = 0.0
    process_depth(frame, DepthRange(0.1, 2.0), output_shape=frame.shape)
