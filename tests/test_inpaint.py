"""Our compiled NS in-painting against OpenCV's: the same float32 values, pixel for pixel."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from piars.envs.depth import DepthNoiseParams, DepthRange, add_sensor_noise
from piars.envs.inpaint import inpaint_ns


def _opencv(image: np.ndarray, missing: np.ndarray, radius: int) -> np.ndarray:
    return cv2.inpaint(image, missing.astype(np.uint8), radius, cv2.INPAINT_NS)


def _image(kind: str, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    height, width = shape
    if kind == "rough":
        return (3.0 * rng.random(shape)).astype(np.float32)
    if kind == "smooth":  # gradients below the 0.01 alignment floor, as on most depth images
        y, x = np.mgrid[0:height, 0:width]
        return (1.0 + 0.004 * x + 0.002 * y
                + 0.001 * rng.standard_normal(shape)).astype(np.float32)
    # few distinct values: ties between neighbours and zero gradients
    return np.round(4.0 * rng.random(shape), 1).astype(np.float32)


@pytest.mark.parametrize("radius", [1, 2, 3])
@pytest.mark.parametrize("kind", ["rough", "smooth", "steps"])
def test_equals_opencv_on_random_masks(kind: str, radius: int):
    rng = np.random.default_rng(100 * radius + len(kind))
    for _ in range(40):
        shape = tuple(int(v) for v in rng.integers(2, 36, size=2))
        image = _image(kind, shape, rng)
        missing = rng.random(shape) < rng.choice([0.03, 0.2, 0.5, 0.95])
        if not missing.any() or missing.all():
            continue
        image[missing] = 0.0
        np.testing.assert_array_equal(inpaint_ns(image, missing, radius),
                                      _opencv(image, missing, radius))


def test_equals_opencv_on_holes_along_every_border():
    rng = np.random.default_rng(7)
    image = _image("rough", (9, 11), rng)
    for missing_index in ([0, 0], [0, 5], [8, 10], [4, 0], [8, 3], [0, 10]):
        missing = np.zeros(image.shape, dtype=bool)
        missing[tuple(missing_index)] = True
        missing[1, 1] = True
        source = image.copy()
        source[missing] = 0.0
        np.testing.assert_array_equal(inpaint_ns(source, missing), _opencv(source, missing, 1))


def test_equals_opencv_on_a_full_size_noisy_depth_frame():
    """A 640x480 frame with the simulator's noise: dropout, edge dropout, far dropout."""
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:480, 0:640]
    clean = (0.6 + 2.8 * y[::-1] / 480.0).astype(np.float32)  # a floor receding to the horizon
    clean[200:330, 250:420] = 0.9  # a box with depth edges
    depth_range = DepthRange(0.2, 3.0)
    noisy = add_sensor_noise(clean, rng, DepthNoiseParams(), depth_range)
    missing = noisy == 0.0
    assert 0.01 < missing.mean() < 0.3
    source = np.minimum(noisy, depth_range.far_m)
    ours = inpaint_ns(source, missing)
    np.testing.assert_array_equal(ours, _opencv(source, missing, 1))
    assert not np.any(ours[missing] == 0.0)


def test_leaves_known_pixels_and_the_input_untouched():
    rng = np.random.default_rng(0)
    image = _image("rough", (12, 12), rng)
    missing = rng.random(image.shape) < 0.3
    before = image.copy()
    filled = inpaint_ns(image, missing)
    np.testing.assert_array_equal(image, before)
    np.testing.assert_array_equal(filled[~missing], image[~missing])
    np.testing.assert_array_equal(inpaint_ns(image, np.zeros_like(missing)), image)


def test_rejects_what_opencv_would_not_take():
    with pytest.raises(ValueError, match="float32"):
        inpaint_ns(np.zeros((4, 4)), np.zeros((4, 4), dtype=bool))
    with pytest.raises(ValueError, match="shape"):
        inpaint_ns(np.zeros((4, 4), np.float32), np.zeros((4, 5), dtype=bool))


def test_in_place_on_a_window_view_equals_the_copying_form():
    from piars.envs.inpaint import inpaint_ns_in_place

    rng = np.random.default_rng(5)
    frame = _image("smooth", (30, 40), rng)
    missing = rng.random(frame.shape) < 0.2
    frame[missing] = 0.0
    window = (slice(3, 25), slice(5, 37))
    expected = inpaint_ns(frame[window], missing[window])
    inpaint_ns_in_place(frame[window], missing[window])
    np.testing.assert_array_equal(frame[window], expected)
    with pytest.raises(ValueError, match="read-only"):
        view = frame.copy()
        view.flags.writeable = False
        inpaint_ns_in_place(view, missing)


def test_warm_up_compiles_the_pipeline_kernel():
    from piars.envs.depth import _mark_missing_and_clip, warm_up_inpainting
    from piars.envs.inpaint import inpaint_holes

    warm_up_inpainting()
    assert _mark_missing_and_clip.signatures and inpaint_holes.signatures


def test_lists_holes_in_raster_order_for_any_width():
    from piars.envs.inpaint import list_holes, workspace_for

    rng = np.random.default_rng(11)
    for shape in [(1, 1), (3, 5), (7, 13), (48, 64)]:  # sizes with and without a partial word
        work = workspace_for(shape)
        missing = rng.random(shape) < 0.3
        work.missing_image[...] = missing
        holes = list_holes(work.missing, shape[1], work.hole_y, work.hole_x)
        rows, cols = np.nonzero(missing)
        assert holes == rows.size
        np.testing.assert_array_equal(work.hole_y[:holes], rows)
        np.testing.assert_array_equal(work.hole_x[:holes], cols)


def test_leaves_its_workspace_as_it_found_it():
    """The scratch arrays are reused across frames: a fill must restore every entry it used."""
    from piars.envs.inpaint import InpaintWorkspace, workspace_for

    rng = np.random.default_rng(12)
    shape = (40, 50)
    fresh = InpaintWorkspace(shape)
    work = workspace_for(shape)
    for fraction in (0.02, 0.5, 0.97):
        image = _image("rough", shape, rng)
        missing = rng.random(shape) < fraction
        first = inpaint_ns(image, missing)
        np.testing.assert_array_equal(work.flags, fresh.flags)
        np.testing.assert_array_equal(work.t, fresh.t)
        np.testing.assert_array_equal(inpaint_ns(image, missing), first)


def test_threads_get_their_own_workspace():
    import threading

    from piars.envs.inpaint import workspace_for

    mine = workspace_for((8, 8))
    theirs = []
    thread = threading.Thread(target=lambda: theirs.append(workspace_for((8, 8))))
    thread.start()
    thread.join()
    assert workspace_for((8, 8)) is mine and theirs[0] is not mine


def test_the_queue_pops_in_the_order_of_a_reference_heap():
    import heapq

    from piars.envs.inpaint import _pop, _push

    rng = np.random.default_rng(13)
    heap = np.empty(2000, np.int64)
    size, reference = 0, []
    for _ in range(6000):
        if size == 0 or rng.random() < 0.55:
            entry = int(rng.integers(0, 1 << 40))
            size = _push(heap, size, np.int64(entry))
            heapq.heappush(reference, entry)
        else:
            top = int(heap[0])
            size = _pop(heap, size)
            assert top == heapq.heappop(reference)
    assert size == len(reference)
