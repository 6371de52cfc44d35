"""Navier-Stokes in-painting with the exact arithmetic of OpenCV's ``cv2.INPAINT_NS``, compiled.

Why our own: the paper's depth pipeline in-paints every raw 640x480 frame with OpenCV's
``INPAINT_NS`` of radius 1 before down-sampling. ``cv2.inpaint`` spends most of its time in
whole-image passes and a linked-list priority queue, about 7 ms per frame on one core here, which
alone breaks the deployment budget of 5 ms for two cameras and the network. This module computes
the same numbers (tested value for value against ``cv2.inpaint`` on random masks, radii 1 to 3,
holes on the image border, and recorded simulator frames) several times faster; see
``benchmarks/deploy_latency.py``.

What OpenCV does, and so what this does, on a float32 image with a hole mask:

- Work on a copy padded by one pixel. Known pixels that touch a hole (4-neighbourhood) form the
  band; they enter a priority queue with arrival time T = 0, in raster order.
- Pop the earliest pixel (smallest T, then first pushed), mark it known, and fill each of its
  4-neighbours that is still a hole: its T is the fast-marching solution from its neighbours,
  its value a weighted mean of the known pixels within ``radius`` (Euclidean). A neighbour's
  weight is ``1 / (|r|^4 + 1)`` times how well the offset r lines up with the isophote there
  (the image gradient turned by 90 degrees, from absolute central or one-sided differences);
  where that alignment is below 0.01 the weight factor is 1e-6 instead, so on smooth depth the
  fill is close to the plain mean of the neighbours. The filled pixel then joins the queue.
- On the image's outermost rows and columns OpenCV's differences read shifted indices; kept.

All sums and products are in float32 in OpenCV's order; T and the final division in float64.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_KNOWN = 0
_BAND = 1
_INSIDE = 2

_F32 = np.float32
_ALIGNMENT_FLOOR = 0.01  # below it, an offset's alignment weight becomes 1e-6
_WEIGHT_EPSILON = _F32(1.0e-6)
_SUM_START = _F32(1.0e-20)  # the weight sum starts here, so a pixel with no neighbour gives 0


@numba.njit(cache=True, nogil=True)
def _arrival_time(i1: int, j1: int, i2: int, j2: int, flags: np.ndarray, t: np.ndarray
                  ) -> np.float32:
    """Fast-marching update from two orthogonal neighbours (float64 inside, as OpenCV)."""
    a11 = np.float64(t[i1, j1])
    a22 = np.float64(t[i2, j2])
    m12 = min(a11, a22)
    if flags[i1, j1] != _INSIDE:
        if flags[i2, j2] != _INSIDE:
            if abs(a11 - a22) >= 1.0:
                solution = 1.0 + m12
            else:
                solution = (a11 + a22 + math.sqrt(2.0 - (a11 - a22) * (a11 - a22))) * 0.5
        else:
            solution = 1.0 + a11
    elif flags[i2, j2] != _INSIDE:
        solution = 1.0 + a22
    else:
        solution = 1.0 + m12
    return np.float32(solution)


@numba.njit(cache=True, nogil=True)
def _before(t_a: np.float32, order_a: int, t_b: np.float32, order_b: int) -> bool:
    return t_a < t_b or (t_a == t_b and order_a < order_b)


@numba.njit(cache=True, nogil=True)
def _push(heap_t: np.ndarray, heap_order: np.ndarray, size: int, t_new: np.float32,
          order_new: int) -> int:
    """Binary-heap insert, ordered by (T, push count): OpenCV's queue order. Returns the size."""
    position = size
    while position > 0:
        parent = (position - 1) >> 1
        if not _before(t_new, order_new, heap_t[parent], heap_order[parent]):
            break
        heap_t[position] = heap_t[parent]
        heap_order[position] = heap_order[parent]
        position = parent
    heap_t[position] = t_new
    heap_order[position] = order_new
    return size + 1


@numba.njit(cache=True, nogil=True)
def _pop(heap_t: np.ndarray, heap_order: np.ndarray, size: int) -> int:
    """Removes the root (read heap_order[0] first); returns the new size."""
    size -= 1
    t_last = heap_t[size]
    order_last = heap_order[size]
    position = 0
    while True:
        child = 2 * position + 1
        if child >= size:
            break
        if child + 1 < size and _before(heap_t[child + 1], heap_order[child + 1],
                                        heap_t[child], heap_order[child]):
            child += 1
        if not _before(heap_t[child], heap_order[child], t_last, order_last):
            break
        heap_t[position] = heap_t[child]
        heap_order[position] = heap_order[child]
        position = child
    heap_t[position] = t_last
    heap_order[position] = order_last
    return size


@numba.njit(cache=True, nogil=True)
def _touches_hole(flags: np.ndarray, i: int, j: int) -> bool:
    return (flags[i - 1, j] == _INSIDE or flags[i + 1, j] == _INSIDE
            or flags[i, j - 1] == _INSIDE or flags[i, j + 1] == _INSIDE)


@numba.njit(cache=True, nogil=True)
def _gradient(out: np.ndarray, flags: np.ndarray, k: int, l: int, km: int, kp: int, lm: int,
              lp: int) -> tuple[np.float32, np.float32]:
    """Absolute differences at known pixel (k, l) (padded coordinates): (down, across)."""
    two = np.float32(2.0)
    if flags[k + 1, l] != _INSIDE:
        if flags[k - 1, l] != _INSIDE:
            down = (abs(out[kp + 1, lm] - out[kp, lm]) + abs(out[kp, lm] - out[km - 1, lm]))
        else:
            down = abs(out[kp + 1, lm] - out[kp, lm]) * two
    elif flags[k - 1, l] != _INSIDE:
        down = abs(out[kp, lm] - out[km - 1, lm]) * two
    else:
        down = np.float32(0.0)
    if flags[k, l + 1] != _INSIDE:
        if flags[k, l - 1] != _INSIDE:
            across = (abs(out[km, lp + 1] - out[km, lm]) + abs(out[km, lm] - out[km, lm - 1]))
        else:
            across = abs(out[km, lp + 1] - out[km, lm]) * two
    elif flags[k, l - 1] != _INSIDE:
        across = abs(out[km, lm] - out[km, lm - 1]) * two
    else:
        across = np.float32(0.0)
    return down, across


@numba.njit(cache=True, nogil=True)
def _weight(out: np.ndarray, flags: np.ndarray, i: int, j: int, k: int, l: int
            ) -> np.float32:
    """The weight of known pixel (k, l) in the fill of hole (i, j) (padded coordinates)."""
    rows, cols = flags.shape
    # OpenCV's indices into the unpadded image, shifted inwards on its outermost rows/columns
    km = k - 1 + (1 if k == 1 else 0)
    kp = k - 1 - (1 if k == rows - 2 else 0)
    lm = l - 1 + (1 if l == 1 else 0)
    lp = l - 1 - (1 if l == cols - 2 else 0)
    ry = np.float32(i - k)
    rx = np.float32(j - l)
    r_sq = rx * rx + ry * ry
    distance_weight = np.float32(1.0) / (r_sq * r_sq + np.float32(1.0))
    down, across = _gradient(out, flags, k, l, km, kp, lm, lp)
    gx = -down
    gy = across
    dot = rx * gx + ry * gy
    if abs(np.float64(dot)) <= _ALIGNMENT_FLOOR:
        alignment = _WEIGHT_EPSILON
    else:
        alignment = abs(dot / np.sqrt(r_sq * (gx * gx + gy * gy)))
    return distance_weight * alignment


@numba.njit(cache=True, nogil=True)
def _fill_value(out: np.ndarray, flags: np.ndarray, i: int, j: int, radius: int) -> np.float32:
    """The NS value of hole (i, j) (padded coordinates) from the known pixels around it."""
    rows, cols = flags.shape
    weighted = np.float32(0.0)
    total = _SUM_START
    if radius == 1:
        # the disc of radius 1 is the 4-neighbourhood; OpenCV's raster order: up, left,
        # right, down
        for q in range(4):
            if q == 0:
                k, l = i - 1, j
            elif q == 1:
                k, l = i, j - 1
            elif q == 2:
                k, l = i, j + 1
            else:
                k, l = i + 1, j
            if 0 < k < rows - 1 and 0 < l < cols - 1 and flags[k, l] != _INSIDE:
                weight = _weight(out, flags, i, j, k, l)
                weighted += weight * out[k - 1, l - 1]
                total += weight
        return np.float32(np.float64(weighted) / np.float64(total))
    for k in range(i - radius, i + radius + 1):
        for l in range(j - radius, j + radius + 1):
            if not (0 < k < rows - 1 and 0 < l < cols - 1):
                continue
            if flags[k, l] == _INSIDE or (l - j) * (l - j) + (k - i) * (k - i) > radius * radius:
                continue
            weight = _weight(out, flags, i, j, k, l)
            weighted += weight * out[k - 1, l - 1]
            total += weight
    return np.float32(np.float64(weighted) / np.float64(total))


@numba.njit(cache=True, nogil=True)
def _inpaint_ns_padded(out: np.ndarray, missing: np.ndarray, radius: int) -> None:
    height, width = out.shape
    rows, cols = height + 2, width + 2
    flags = np.zeros((rows, cols), np.uint8)
    # arrival times are read only on holes, the band and the padding ring (the 4-neighbours of
    # a hole); OpenCV starts them all at 1e6, the band then at 0
    t = np.empty((rows, cols), np.float32)
    far = np.float32(1.0e6)
    t[0, :] = far
    t[rows - 1, :] = far
    t[:, 0] = far
    t[:, cols - 1] = far
    holes = 0
    for y in range(height):
        for x in range(width):
            if missing[y, x]:
                flags[y + 1, x + 1] = _INSIDE
                t[y + 1, x + 1] = far
                holes += 1
    if holes == 0:
        return
    # The queue. Band pixels (T = 0) all come before filled pixels (T > 0), in raster order, so
    # they are a plain list; the filled ones go to a heap. Only a popped pixel's hole neighbours
    # matter (KNOWN and BAND act alike everywhere else), so a filled pixel with no hole next to
    # it is never queued: holes only ever become known, so it would pop and do nothing.
    band_i = np.empty(4 * holes, np.int32)
    band_j = np.empty(4 * holes, np.int32)
    band = 0
    for i in range(1, rows - 1):
        for j in range(1, cols - 1):
            if flags[i, j] == _KNOWN and _touches_hole(flags, i, j):
                flags[i, j] = _BAND
                t[i, j] = 0.0
                band_i[band] = i
                band_j[band] = j
                band += 1
    slot_i = np.empty(holes, np.int32)
    slot_j = np.empty(holes, np.int32)
    heap_t = np.empty(holes, np.float32)
    heap_order = np.empty(holes, np.int64)
    size = 0
    pushes = band  # OpenCV's push counter: the band took the first numbers
    next_band = 0
    while next_band < band or size > 0:
        if next_band < band:
            ii = band_i[next_band]
            jj = band_j[next_band]
            next_band += 1
        else:
            slot = heap_order[0] - band
            size = _pop(heap_t, heap_order, size)
            ii = slot_i[slot]
            jj = slot_j[slot]
        flags[ii, jj] = _KNOWN
        for q in range(4):
            if q == 0:
                i, j = ii - 1, jj
            elif q == 1:
                i, j = ii, jj - 1
            elif q == 2:
                i, j = ii + 1, jj
            else:
                i, j = ii, jj + 1
            if i <= 0 or j <= 0 or i > rows - 1 or j > cols - 1:
                continue
            if flags[i, j] != _INSIDE:
                continue
            dist = min(min(_arrival_time(i - 1, j, i, j - 1, flags, t),
                           _arrival_time(i + 1, j, i, j - 1, flags, t)),
                       min(_arrival_time(i - 1, j, i, j + 1, flags, t),
                           _arrival_time(i + 1, j, i, j + 1, flags, t)))
            t[i, j] = dist
            out[i - 1, j - 1] = _fill_value(out, flags, i, j, radius)
            flags[i, j] = _BAND
            if _touches_hole(flags, i, j):
                slot_i[pushes - band] = i
                slot_j[pushes - band] = j
                size = _push(heap_t, heap_order, size, dist, pushes)
            pushes += 1


def _checked(image: np.ndarray, missing: np.ndarray, caller: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.float32:
        raise ValueError(f"{caller}: image must be a 2-d float32 array, got "
                         f"{getattr(image, 'dtype', type(image).__name__)} with shape "
                         f"{getattr(image, 'shape', None)}")
    mask = np.asarray(missing)
    if mask.shape != image.shape:
        raise ValueError(f"{caller}: missing has shape {mask.shape}, image {image.shape}")
    if mask.dtype != np.bool_:
        mask = mask != 0
    return image, mask


def _reach(radius: float) -> int:
    return min(max(int(np.round(radius)), 1), 100)  # OpenCV: cvRound, then clamped to [1, 100]


def inpaint_ns(image: np.ndarray, missing: np.ndarray, radius: float = 1.0) -> np.ndarray:
    """``cv2.inpaint(image, missing, radius, cv2.INPAINT_NS)`` for a float32 (H, W) image.

    ``missing`` is a boolean or 0/1 mask of the same shape; returns a new float32 array. The
    radius is rounded and clamped to [1, 100] as OpenCV does.
    """
    source, mask = _checked(np.asarray(image), missing, "inpaint_ns")
    out = source.copy()
    _inpaint_ns_padded(out, mask, _reach(radius))
    return out


def inpaint_ns_in_place(image: np.ndarray, missing: np.ndarray, radius: float = 1.0) -> None:
    """`inpaint_ns` writing into ``image``, which may be a view (a window of a larger frame)."""
    view, mask = _checked(image, missing, "inpaint_ns_in_place")
    if not view.flags.writeable:
        raise ValueError("inpaint_ns_in_place: image is read-only")
    _inpaint_ns_padded(view, mask, _reach(radius))
