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

How this is faster with the same numbers: the work is proportional to the holes, not the image
(`inpaint_holes` takes the list of holes and reuses a workspace instead of scanning, padding
and clearing whole images; the band's first fills come from a merge, see there); the gradient
and the alignment floor select between precomputed cases instead of branching on which
neighbours are holes and on the noise (mispredicted branches were most of the cost); the queue
is a 4-ary heap of packed int64 keys.
"""

from __future__ import annotations

import math
import threading

import numba
import numpy as np

_KNOWN = 0
_BAND = 1
_INSIDE = 2

_F32 = np.float32
_ALIGNMENT_FLOOR = 0.01  # below it, an offset's alignment weight becomes 1e-6
_WEIGHT_EPSILON = _F32(1.0e-6)
_SUM_START = _F32(1.0e-20)  # the weight sum starts here, so a pixel with no neighbour gives 0


@numba.njit(cache=True, nogil=True, error_model="numpy")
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


# The queue's entries are packed into one int64: the float32 arrival time's bits (times are
# positive, and positive floats order as their bit patterns do) above the push count, so one
# integer comparison gives OpenCV's order (earliest time first, then first pushed).
_ORDER_BITS = 32
_ORDER_MASK = (1 << _ORDER_BITS) - 1


# A 4-ary heap: half the levels of a binary one, and the four children of a node share a
# cache line.
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _push(heap: np.ndarray, size: int, entry: np.int64) -> int:
    """Heap insert; returns the new size."""
    position = size
    while position > 0:
        parent = (position - 1) >> 2
        if heap[parent] <= entry:
            break
        heap[position] = heap[parent]
        position = parent
    heap[position] = entry
    return size + 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _pop(heap: np.ndarray, size: int) -> int:
    """Removes the root (read heap[0] first); returns the new size.

    Floyd's order: the gap left by the root goes down to a leaf by the smallest child, then the
    last entry rises from there (new entries are late, so it rarely rises far).
    """
    size -= 1
    last = heap[size]
    position = 0
    first = 1
    while first + 3 < size:
        best = first
        smallest = heap[first]
        for child in range(first + 1, first + 4):
            if heap[child] < smallest:
                smallest = heap[child]
                best = child
        heap[position] = smallest
        position = best
        first = 4 * position + 1
    if first < size:  # a last, partial group of children
        best = first
        smallest = heap[first]
        for child in range(first + 1, size):
            if heap[child] < smallest:
                smallest = heap[child]
                best = child
        heap[position] = smallest
        position = best
    while position > 0:
        parent = (position - 1) >> 2
        if heap[parent] <= last:
            break
        heap[position] = heap[parent]
        position = parent
    heap[position] = last
    return size


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _touches_hole(flags: np.ndarray, i: int, j: int) -> bool:
    return (flags[i - 1, j] == _INSIDE or flags[i + 1, j] == _INSIDE
            or flags[i, j - 1] == _INSIDE or flags[i, j + 1] == _INSIDE)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gradient(out: np.ndarray, flags: np.ndarray, k: int, l: int, km: int, kp: int, lm: int,
              lp: int) -> tuple[np.float32, np.float32]:
    """Absolute differences at known pixel (k, l) (padded coordinates): (down, across)."""
    two = np.float32(2.0)
    # every case computed, one selected: which neighbours are holes varies from pixel to pixel,
    # so branches would be mispredicted (all reads are inside the image: the indices are
    # shifted inwards on its outer rows and columns)
    below = flags[k + 1, l] != _INSIDE
    above = flags[k - 1, l] != _INSIDE
    down_1 = abs(out[kp + 1, lm] - out[kp, lm])
    down_2 = abs(out[kp, lm] - out[km - 1, lm])
    down_both = down_1 + down_2
    down_1 = down_1 * two
    down_2 = down_2 * two
    down = (down_both if above else down_1) if below else (down_2 if above else np.float32(0.0))
    right = flags[k, l + 1] != _INSIDE
    left = flags[k, l - 1] != _INSIDE
    across_1 = abs(out[km, lp + 1] - out[km, lm])
    across_2 = abs(out[km, lm] - out[km, lm - 1])
    across_both = across_1 + across_2
    across_1 = across_1 * two
    across_2 = across_2 * two
    across = ((across_both if left else across_1) if right
              else (across_2 if left else np.float32(0.0)))
    return down, across


@numba.njit(cache=True, nogil=True, error_model="numpy")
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
    # both branches computed and one selected: the test depends on the noise in the depth, so
    # a branch would be mispredicted about half the time (0/0 gives NaN, never selected)
    aligned = abs(dot / np.sqrt(r_sq * (gx * gx + gy * gy)))
    alignment = _WEIGHT_EPSILON if abs(np.float64(dot)) <= _ALIGNMENT_FLOOR else aligned
    return distance_weight * alignment


@numba.njit(cache=True, nogil=True, error_model="numpy")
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _fill_hole(out: np.ndarray, flags: np.ndarray, t: np.ndarray, i: int, j: int, radius: int
               ) -> np.float32:
    """Fills hole (i, j) (padded coordinates): its arrival time, its value; returns the time."""
    dist = min(min(_arrival_time(i - 1, j, i, j - 1, flags, t),
                   _arrival_time(i + 1, j, i, j - 1, flags, t)),
               min(_arrival_time(i - 1, j, i, j + 1, flags, t),
                   _arrival_time(i + 1, j, i, j + 1, flags, t)))
    t[i, j] = dist
    out[i - 1, j - 1] = _fill_value(out, flags, i, j, radius)
    flags[i, j] = _BAND
    return dist


_NO_KEY = np.iinfo(np.int64).max


@numba.njit(cache=True, nogil=True, error_model="numpy")
def inpaint_holes(out: np.ndarray, hole_y: np.ndarray, hole_x: np.ndarray, holes: int,
                  radius: int, flags: np.ndarray, t: np.ndarray) -> None:
    """In-paints the ``holes`` pixels listed, in raster order, by ``hole_y[:holes]``,
    ``hole_x[:holes]`` of ``out`` (H, W), in place; the work is proportional to the holes.

    ``flags`` (H + 2, W + 2) uint8 and ``t`` float32 are a workspace from `InpaintWorkspace`
    (zero, with ``t`` at 1e6 on its outer ring); they are left as they were given.

    OpenCV's queue starts with the band (the known pixels next to a hole, T = 0) in raster order,
    and every band pixel, when it comes out, fills the neighbours that are still holes in the
    order up, left, down, right. So a hole with a known neighbour is filled by the first of them
    in raster order (up, left, right, down), and these fills come in the order of (that
    neighbour's position, the direction from it). The holes filled from above, from the side and
    from below are each already in that order when listed in raster order, so a three-way merge
    gives the sequence without visiting the known pixels. The holes left (inside larger holes)
    are filled from the heap afterwards, as OpenCV does.
    """
    rows, cols = flags.shape
    far = np.float32(1.0e6)
    for h in range(holes):
        flags[hole_y[h] + 1, hole_x[h] + 1] = _INSIDE
        t[hole_y[h] + 1, hole_x[h] + 1] = far
    # the band-phase fills, one sorted list per direction: key = 4 * filler index + direction
    keys = np.empty((3, holes + 1), np.int64)
    which = np.empty((3, holes), np.int32)
    counts = np.zeros(3, np.int64)
    for h in range(holes):
        i = hole_y[h] + 1
        j = hole_x[h] + 1
        if i > 1 and flags[i - 1, j] != _INSIDE:
            stream, key = 0, ((i - 1) * cols + j) * 4 + 2  # filled from above: its "down"
        elif j > 1 and flags[i, j - 1] != _INSIDE:
            stream, key = 1, (i * cols + j - 1) * 4 + 3  # from the left: its "right"
        elif j < cols - 2 and flags[i, j + 1] != _INSIDE:
            stream, key = 1, (i * cols + j + 1) * 4 + 1  # from the right: its "left"
        elif i < rows - 2 and flags[i + 1, j] != _INSIDE:
            stream, key = 2, ((i + 1) * cols + j) * 4 + 0  # from below: its "up"
        else:
            continue  # inside a larger hole: filled from the heap
        keys[stream, counts[stream]] = key
        which[stream, counts[stream]] = h
        counts[stream] += 1
    for stream in range(3):
        keys[stream, counts[stream]] = _NO_KEY
    # the heap of filled pixels that still touch a hole, ordered by (T, fill count)
    slot_i = np.empty(holes, np.int32)
    slot_j = np.empty(holes, np.int32)
    heap = np.empty(holes, np.int64)
    time_bits = np.empty(1, np.float32)
    time_bits_u32 = time_bits.view(np.uint32)
    size = 0
    fills = 0
    next_0 = next_1 = next_2 = 0
    while True:
        key_0 = keys[0, next_0]
        key_1 = keys[1, next_1]
        key_2 = keys[2, next_2]
        if key_0 < key_1 and key_0 < key_2:
            h = which[0, next_0]
            next_0 += 1
        elif key_1 < key_2:
            h = which[1, next_1]
            next_1 += 1
        elif key_2 != _NO_KEY:
            h = which[2, next_2]
            next_2 += 1
        else:
            break
        i = hole_y[h] + 1
        j = hole_x[h] + 1
        dist = _fill_hole(out, flags, t, i, j, radius)
        if _touches_hole(flags, i, j):
            slot_i[fills] = i
            slot_j[fills] = j
            time_bits[0] = dist
            size = _push(heap, size, (np.int64(time_bits_u32[0]) << _ORDER_BITS) | fills)
        fills += 1
    # (the fill-and-queue lines below repeat the ones above on purpose: as a shared function,
    # even one numba inlines, the kernel took 11-16 % longer)
    while size > 0:
        slot = heap[0] & _ORDER_MASK
        size = _pop(heap, size)
        ii = slot_i[slot]
        jj = slot_j[slot]
        for q in range(4):
            if q == 0:
                i, j = ii - 1, jj
            elif q == 1:
                i, j = ii, jj - 1
            elif q == 2:
                i, j = ii + 1, jj
            else:
                i, j = ii, jj + 1
            if flags[i, j] != _INSIDE:  # the padding ring is never a hole
                continue
            dist = _fill_hole(out, flags, t, i, j, radius)
            if _touches_hole(flags, i, j):
                slot_i[fills] = i
                slot_j[fills] = j
                time_bits[0] = dist
                size = _push(heap, size, (np.int64(time_bits_u32[0]) << _ORDER_BITS) | fills)
            fills += 1
    for h in range(holes):  # give the workspace back as it came
        flags[hole_y[h] + 1, hole_x[h] + 1] = _KNOWN
        t[hole_y[h] + 1, hole_x[h] + 1] = 0.0


class InpaintWorkspace:
    """The scratch arrays of `inpaint_holes` for one frame size, reused from call to call.

    Allocating and clearing them for every frame would cost as much as in-painting the holes of
    a typical depth frame; `inpaint_holes` only touches and restores the entries at the holes.
    ``missing`` is a hole mask to fill before `list_holes` (``missing_image`` is its (H, W)
    view; the flat array is padded to whole 8-byte words, and the padding stays 0).
    """

    def __init__(self, shape: tuple[int, int]) -> None:
        height, width = (int(n) for n in shape)
        self.shape = (height, width)
        self.flags = np.zeros((height + 2, width + 2), np.uint8)
        self.t = np.zeros((height + 2, width + 2), np.float32)
        # OpenCV starts every arrival time at 1e6 and the band at 0; only the padding ring (the
        # outer neighbours of border holes) and the holes are read before they are set
        self.t[0, :] = self.t[-1, :] = self.t[:, 0] = self.t[:, -1] = 1.0e6
        self.hole_y = np.empty(height * width, np.int32)
        self.hole_x = np.empty(height * width, np.int32)
        self.missing = np.zeros(-(-height * width // 8) * 8, np.uint8)
        self.missing_image = self.missing[:height * width].reshape(height, width)


_workspaces = threading.local()


def workspace_for(shape: tuple[int, int]) -> InpaintWorkspace:
    """This thread's workspace for frames of ``shape`` (threads must not share one)."""
    cache = getattr(_workspaces, "by_shape", None)
    if cache is None:
        cache = _workspaces.by_shape = {}
    key = (int(shape[0]), int(shape[1]))
    if key not in cache:
        cache[key] = InpaintWorkspace(key)
    return cache[key]


@numba.njit(cache=True, nogil=True)
def list_holes(missing: np.ndarray, width: int, hole_y: np.ndarray, hole_x: np.ndarray) -> int:
    """Lists the nonzero entries of the flat mask ``missing`` (a workspace's, padded to whole
    8-byte words) in raster order as (row, column) of a ``width``-wide image; returns the count.

    Holes are a few percent of a depth frame, so most 8-pixel words are all zero and skipped.
    """
    words = missing.view(np.uint64)
    holes = 0
    for word in range(words.size):
        if words[word] != 0:
            for pixel in range(8 * word, 8 * word + 8):
                if missing[pixel]:
                    row = pixel // width
                    hole_y[holes] = row
                    hole_x[holes] = pixel - row * width
                    holes += 1
    return holes


def _inpaint_with_mask(out: np.ndarray, missing: np.ndarray, radius: int) -> None:
    work = workspace_for(out.shape)
    work.missing_image[...] = missing
    holes = list_holes(work.missing, out.shape[1], work.hole_y, work.hole_x)
    if holes:
        inpaint_holes(out, work.hole_y, work.hole_x, holes, radius, work.flags, work.t)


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
    _inpaint_with_mask(out, mask, _reach(radius))
    return out


def inpaint_ns_in_place(image: np.ndarray, missing: np.ndarray, radius: float = 1.0) -> None:
    """`inpaint_ns` writing into ``image``, which may be a view (a window of a larger frame)."""
    view, mask = _checked(image, missing, "inpaint_ns_in_place")
    if not view.flags.writeable:
        raise ValueError("inpaint_ns_in_place: image is read-only")
    _inpaint_with_mask(view, mask, _reach(radius))
