"""The shared depth pipeline: in-painting, down-sampling, clipping and the sensor-noise model."""

import numpy as np
import pytest

from piars.envs.depth import (
    NO_NOISE,
    DepthNoiseParams,
    DepthRange,
    add_sensor_noise,
    process_depth,
)
from piars.errors import ConfigError

RANGE = DepthRange(near_m=0.1, far_m=3.0)


def _ramp(height: int, width: int) -> np.ndarray:
    """A tilted plane: depth grows from 0.5 m (left) to 2.5 m (right)."""
    x = (np.arange(width, dtype=np.float32) + 0.5) / width
    return np.tile(0.5 + 2.0 * x, (height, 1)).astype(np.float32)


@pytest.mark.parametrize("missing", [np.nan, 0.0])
def test_hole_in_a_plane_is_filled_between_its_neighbours(missing):
    depth = _ramp(480, 640)
    depth[200:260, 300:360] = missing
    out = process_depth(depth, RANGE)
    assert out.shape == (24, 32) and out.dtype == np.float32
    assert np.isfinite(out).all()
    # Output pixels covering the hole (20 px per output pixel): columns 15-17, rows 10-12.
    left, right = depth[230, 299], depth[230, 360]
    hole = out[10:13, 15:18]
    assert (hole >= left - 1e-4).all() and (hole <= right + 1e-4).all()
    # A plane in-paints to nearly the plane itself (the hole spans 0.19 m of depth).
    reference = process_depth(_ramp(480, 640), RANGE)
    assert np.abs(out - reference).max() < 0.1


def test_real_size_and_sim_size_frames_of_one_scene_agree():
    def scene(height, width):
        depth = _ramp(height, width)
        # A box in the middle of the view, 0.8 m away.
        depth[height // 3: 2 * height // 3, width // 4: width // 2] = 0.8
        return depth

    real = process_depth(scene(480, 640), RANGE)
    sim = process_depth(scene(48, 64), RANGE)
    assert np.abs(real - sim).max() < 0.02


def test_range_clipping_and_missing_pixels():
    depth = np.full((48, 64), 5.0, dtype=np.float32)  # beyond the far range
    depth[:, :32] = 1.0
    depth[0, 0] = 0.05  # nearer than the camera can measure: missing
    depth[1, 1] = np.inf
    out = process_depth(depth, RANGE)
    assert out.max() <= RANGE.far_m + 1e-6 and out.min() >= RANGE.near_m
    np.testing.assert_allclose(out[:, 20:], RANGE.far_m, atol=1e-5)
    np.testing.assert_allclose(out[:, :14], 1.0, atol=1e-5)


def test_a_frame_with_nothing_valid_reads_as_far():
    out = process_depth(np.full((480, 640), np.nan, dtype=np.float32), RANGE)
    np.testing.assert_array_equal(out, np.full((24, 32), RANGE.far_m, dtype=np.float32))


def test_input_is_not_modified_and_any_float_dtype_is_accepted():
    depth = _ramp(48, 64).astype(np.float64)
    depth[5, 5] = np.nan
    before = depth.copy()
    out = process_depth(depth, RANGE)
    np.testing.assert_array_equal(np.isnan(depth), np.isnan(before))
    assert out.dtype == np.float32
    # a float32 frame is read in place, never written, and a strided view reads as its copy
    frame = before.astype(np.float32)
    kept = frame.copy()
    np.testing.assert_array_equal(process_depth(frame, RANGE), out)
    np.testing.assert_array_equal(frame, kept)
    wide = np.zeros((48, 128), np.float32)
    wide[:, ::2] = frame
    np.testing.assert_array_equal(process_depth(wide[:, ::2], RANGE), out)


def test_bad_input_raises_config_error():
    with pytest.raises(ConfigError, match="raw_depth_m"):
        process_depth(np.ones((10, 10), dtype=np.float32), RANGE)
    with pytest.raises(ConfigError, match="raw_depth_m"):
        process_depth(np.ones((48, 64, 1), dtype=np.float32), RANGE)
    with pytest.raises(ConfigError, match="near_m"):
        DepthRange(near_m=2.0, far_m=1.0)
    with pytest.raises(ConfigError, match="dropout_probability"):
        DepthNoiseParams(dropout_probability=1.5)


def test_noise_grows_with_depth_and_is_reproducible():
    params = DepthNoiseParams(dropout_probability=0.0, edge_dropout_probability=0.0)
    near = np.full((200, 200), 0.5, dtype=np.float32)
    far = np.full((200, 200), 2.5, dtype=np.float32)
    std_near = np.std(add_sensor_noise(near, np.random.default_rng(0), params) - near)
    std_far = np.std(add_sensor_noise(far, np.random.default_rng(0), params) - far)
    expected_near = params.std_base_m + params.std_quadratic_per_m * 0.25
    expected_far = params.std_base_m + params.std_quadratic_per_m * 6.25
    assert abs(std_near - expected_near) < 0.1 * expected_near
    assert abs(std_far - expected_far) < 0.1 * expected_far
    a = add_sensor_noise(far, np.random.default_rng(3), DepthNoiseParams())
    b = add_sensor_noise(far, np.random.default_rng(3), DepthNoiseParams())
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(add_sensor_noise(far, np.random.default_rng(3), NO_NOISE), far)


def test_missing_pixels_random_edges_and_far():
    depth = np.full((100, 100), 1.0, dtype=np.float32)
    depth[:, 50:] = 2.0  # one depth edge at column 50
    depth[:10, :] = 4.0  # beyond the far range
    params = DepthNoiseParams(dropout_probability=0.05, edge_dropout_probability=1.0,
                              std_base_m=0.0, std_quadratic_per_m=0.0)
    noisy = add_sensor_noise(depth, np.random.default_rng(1), params, RANGE)
    missing = noisy == 0.0
    assert missing[:10].all()  # far dropout
    assert missing[10:, 49:51].all()  # both sides of the edge
    interior = missing[10:, :40]
    assert 0.03 < interior.mean() < 0.07
    filled = process_depth(noisy, RANGE)
    assert np.isfinite(filled).all() and filled.min() >= RANGE.near_m


def test_inpainting_the_holes_bounding_box_equals_the_whole_frame():
    """Clustered holes: process_depth in-paints only their box, cv2 the whole frame."""
    y, x = np.mgrid[0:480, 0:640]
    depth = (0.5 + 2.0 * x / 640 + 0.3 * np.sin(y / 20.0)).astype(np.float32)
    depth[100:180, 300:380] = 0.0
    depth[300:304, 500:560] = 0.0
    np.testing.assert_array_equal(process_depth(depth, RANGE, depth.shape),
                                  _opencv_pipeline(depth, RANGE, depth.shape))


def _opencv_pipeline(raw, depth_range, output_shape):
    """The pipeline written with numpy and cv2.inpaint: the reference for process_depth."""
    import cv2

    depth = np.array(raw, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        missing = ~((depth >= depth_range.near_m) & (depth < np.inf))
    np.minimum(depth, depth_range.far_m, out=depth)
    if missing.any():
        if missing.all():
            depth.fill(depth_range.far_m)
        else:
            depth[missing] = 0.0
            depth = cv2.inpaint(depth, missing.astype(np.uint8), 1, cv2.INPAINT_NS)
            np.clip(depth, depth_range.near_m, depth_range.far_m, out=depth)
    if depth.shape != output_shape:
        depth = cv2.resize(depth, (output_shape[1], output_shape[0]),
                           interpolation=cv2.INTER_AREA)
    return depth


@pytest.mark.parametrize("shape", [(48, 64), (480, 640)])
def test_process_depth_equals_the_numpy_and_opencv_pipeline(shape):
    from piars.envs.depth import DepthNoiseParams, add_sensor_noise

    rng = np.random.default_rng(shape[0])
    y, x = np.mgrid[0:shape[0], 0:shape[1]]
    clean = (0.5 + 3.0 * y[::-1] / shape[0] + 0.2 * np.sin(x / 9.0)).astype(np.float32)
    noisy = add_sensor_noise(clean, rng, DepthNoiseParams(), RANGE)
    odd = rng.random(shape)
    noisy[odd < 0.003] = np.nan
    noisy[(odd >= 0.003) & (odd < 0.005)] = np.inf
    noisy[(odd >= 0.005) & (odd < 0.006)] = -np.inf
    noisy[(odd >= 0.006) & (odd < 0.008)] = -0.5
    noisy[(odd >= 0.008) & (odd < 0.010)] = np.float32(RANGE.near_m)  # exactly at the limit
    noisy[(odd >= 0.010) & (odd < 0.012)] = np.nextafter(np.float32(RANGE.near_m), np.float32(0))
    noisy[(odd >= 0.012) & (odd < 0.014)] = np.float32(RANGE.far_m)
    for raw in (noisy, noisy.astype(np.float64), np.where(np.isfinite(noisy), clean, clean)):
        for output_shape in ((24, 32), shape):
            np.testing.assert_array_equal(process_depth(raw, RANGE, output_shape),
                                          _opencv_pipeline(raw, RANGE, output_shape))
    all_missing = np.zeros(shape, np.float32)
    np.testing.assert_array_equal(process_depth(all_missing, RANGE),
                                  _opencv_pipeline(all_missing, RANGE, (24, 32)))
