"""Planar-depth ray casting against MuJoCo's primitive geoms, compiled with numba.

`mujoco.mj_multiRay` tests every ray against every geom of the model (about 3.8 ms of CPU for a
64x48 frame over a stone course, measured at load ~10). The depth cameras need less: the few
geom types the worlds use (plane, sphere, capsule, box), the geoms in front of the camera and
within its range, and the first hit along each ray. This kernel does that: it culls the geoms by
their bounding spheres once per frame, then intersects each survivor, in its own frame (slabs
for boxes, quadratics for spheres and capsules), with the rays of the pixels its bounding sphere
can cover, so that a scene of many small geoms (quincuncial piles, rooms of boxes) costs in
proportion to the pixels they cover, not to the geoms times the pixels. Rays are scaled to
unit length along the optical axis, so a hit's ray parameter is its planar depth.
`tests/test_cameras.py` checks it against `mj_multiRay` pixel by pixel on a stone course with
the robot in view.
"""

from __future__ import annotations

import math

import numba
import numpy as np

PLANE, SPHERE, CAPSULE, BOX = 0, 2, 3, 6  # mujoco.mjtGeom values
SPAN_MARGIN_PX = 1  # pixels added around each geom's rectangle, against rounding at its edge
SPAN_MIN_DEPTH_M = 1e-3  # a bounding sphere closer to the image plane is tested on every pixel


@numba.njit(cache=True, nogil=True)
def _ray_box(ox, oy, oz, dx, dy, dz, hx, hy, hz) -> float:
    """Smallest t > 0 at which o + t d enters the box |x| <= h (geom frame); inf on a miss."""
    t_near, t_far = -math.inf, math.inf
    for o, d, h in ((ox, dx, hx), (oy, dy, hy), (oz, dz, hz)):
        if abs(d) < 1e-15:
            if o < -h or o > h:
                return math.inf
        else:
            t1 = (-h - o) / d
            t2 = (h - o) / d
            if t1 > t2:
                t1, t2 = t2, t1
            if t1 > t_near:
                t_near = t1
            if t2 < t_far:
                t_far = t2
            if t_near > t_far:
                return math.inf
    if t_far < 0.0:
        return math.inf
    return t_near if t_near > 0.0 else math.inf


@numba.njit(cache=True, nogil=True)
def _ray_sphere(ox, oy, oz, dx, dy, dz, r) -> float:
    a = dx * dx + dy * dy + dz * dz
    b = ox * dx + oy * dy + oz * dz
    c = ox * ox + oy * oy + oz * oz - r * r
    disc = b * b - a * c
    if disc < 0.0:
        return math.inf
    t = (-b - math.sqrt(disc)) / a
    return t if t > 0.0 else math.inf


@numba.njit(cache=True, nogil=True)
def _ray_capsule(ox, oy, oz, dx, dy, dz, r, half_length) -> float:
    """A capsule along the geom's z axis: a cylinder of radius r, |z| <= half_length, and caps."""
    best = math.inf
    a = dx * dx + dy * dy
    if a > 1e-15:
        b = ox * dx + oy * dy
        c = ox * ox + oy * oy - r * r
        disc = b * b - a * c
        if disc >= 0.0:
            t = (-b - math.sqrt(disc)) / a
            if t > 0.0 and abs(oz + t * dz) <= half_length:
                best = t
    for cz in (half_length, -half_length):
        t = _ray_sphere(ox, oy, oz - cz, dx, dy, dz, r)
        if t < best:
            best = t
    return best


@numba.njit(cache=True, nogil=True)
def _span(ascending, lo, hi) -> tuple[int, int]:
    """[first, last] indices of an ascending array's entries within [lo, hi], widened by
    SPAN_MARGIN_PX on each side and clipped to the array (first > last when empty)."""
    n = ascending.shape[0]
    first = 0
    while first < n and ascending[first] < lo:
        first += 1
    last = n - 1
    while last >= 0 and ascending[last] > hi:
        last -= 1
    return max(first - SPAN_MARGIN_PX, 0), min(last + SPAN_MARGIN_PX, n - 1)


@numba.njit(cache=True, nogil=True)
def _tangent_range(x, z, r) -> tuple[float, float]:
    """The range of x' / z' over the ball of radius r around (x, z), for z > r: its points lie
    in the box [x +- r] x [z +- r], over which x' / z' is monotone in each coordinate, so the
    extremes are at the box's corners."""
    a, b = (x - r) / (z - r), (x - r) / (z + r)
    c, d = (x + r) / (z - r), (x + r) / (z + r)
    return min(a, b, c, d), max(a, b, c, d)


@numba.njit(cache=True, nogil=True)
def _box_tangent_range(cu, cv, cf, lk, half, u_lo, u_hi, v_lo, v_hi):
    """The tangent ranges of a box's eight corners (camera coordinates: the centre plus the
    half-extents along the box axes, whose camera components lk[3:12] holds), or the given
    ranges if a corner is not in front of the image plane. A box in front of the camera
    projects inside the hull of its corners' projections."""
    lo_u, hi_u, lo_v, hi_v = math.inf, -math.inf, math.inf, -math.inf
    for sx in (-half[0], half[0]):
        for sy in (-half[1], half[1]):
            for sz in (-half[2], half[2]):
                x = cu + sx * lk[3] + sy * lk[4] + sz * lk[5]
                y = cv + sx * lk[6] + sy * lk[7] + sz * lk[8]
                z = cf + sx * lk[9] + sy * lk[10] + sz * lk[11]
                if z <= SPAN_MIN_DEPTH_M:
                    return u_lo, u_hi, v_lo, v_hi
                lo_u, hi_u = min(lo_u, x / z), max(hi_u, x / z)
                lo_v, hi_v = min(lo_v, y / z), max(hi_v, y / z)
    return lo_u, hi_u, lo_v, hi_v


@numba.njit(cache=True, nogil=True)
def planar_depth(eye, u_columns, v_rows, right, up, forward, geom_type, geom_pos, geom_mat,
                 geom_size, geom_rbound, far_m, out) -> None:
    """out[row * W + col] = planar depth along the camera-frame ray (u_columns[col], v_rows[row],
    1) (x right, y up, z forward; u ascending, v descending), far_m on a miss.

    geom_* are MuJoCo's arrays (world positions, row-major rotation matrices, sizes, bounding
    radii, 0 for planes) of the geoms the camera may see. Each geom is tested only on the pixels
    its bounding sphere can cover (a conservative rectangle), in geom order, so every pixel sees
    the same sequence of tests, and gets the same depth to the last bit, as when each ray is
    tested against every geom; a scene of many small geoms (piles, rooms) then costs in
    proportion to the pixels they cover."""
    width, height = u_columns.shape[0], v_rows.shape[0]
    v_ascending = v_rows[::-1].copy()
    n_geoms = geom_type.shape[0]
    keep = np.empty(n_geoms, dtype=np.int64)
    # Per kept geom: the eye in the geom frame, the camera axes in the geom frame, the centre
    # relative to the eye (world) and the bounding radius.
    local = np.empty((n_geoms, 12))
    centre = np.empty((n_geoms, 4))
    kept = 0
    for g in range(n_geoms):
        px = geom_pos[g, 0] - eye[0]
        py = geom_pos[g, 1] - eye[1]
        pz = geom_pos[g, 2] - eye[2]
        r = geom_rbound[g]
        if geom_type[g] != PLANE:
            ahead = px * forward[0] + py * forward[1] + pz * forward[2]
            if ahead < -r:
                continue  # entirely behind the camera
            if px * px + py * py + pz * pz > (far_m * 2.0 + r) ** 2:
                continue  # beyond the longest ray's reach (corner rays are under 2x longer)
        m = geom_mat[g]
        local[kept, 0] = -(m[0] * px + m[3] * py + m[6] * pz)
        local[kept, 1] = -(m[1] * px + m[4] * py + m[7] * pz)
        local[kept, 2] = -(m[2] * px + m[5] * py + m[8] * pz)
        for j, axis in enumerate((right, up, forward)):
            local[kept, 3 + 3 * j] = m[0] * axis[0] + m[3] * axis[1] + m[6] * axis[2]
            local[kept, 4 + 3 * j] = m[1] * axis[0] + m[4] * axis[1] + m[7] * axis[2]
            local[kept, 5 + 3 * j] = m[2] * axis[0] + m[5] * axis[1] + m[8] * axis[2]
        # The centre in camera coordinates (right, up, forward), for the bounding-sphere test.
        centre[kept, 0] = px * right[0] + py * right[1] + pz * right[2]
        centre[kept, 1] = px * up[0] + py * up[1] + pz * up[2]
        centre[kept, 2] = px * forward[0] + py * forward[1] + pz * forward[2]
        centre[kept, 3] = r
        keep[kept] = g
        kept += 1
    # Per pixel, the squared length of its ray and that length (the same for every geom).
    ww_px = np.empty(width * height)
    length_px = np.empty(width * height)
    for row in range(height):
        v = v_rows[row]
        for col in range(width):
            u = u_columns[col]
            ww = u * u + v * v + 1.0
            ww_px[row * width + col] = ww
            length_px[row * width + col] = math.sqrt(ww)
    for i in range(width * height):
        out[i] = far_m
    for k in range(kept):
        g = keep[k]
        kind = geom_type[g]
        cu, cv, cf, r = centre[k, 0], centre[k, 1], centre[k, 2], centre[k, 3]
        lk = local[k]
        row0, row1, col0, col1 = 0, height - 1, 0, width - 1
        if kind != PLANE and cf - r > SPAN_MIN_DEPTH_M:
            u_lo, u_hi = _tangent_range(cu, cf, r)
            v_lo, v_hi = _tangent_range(cv, cf, r)
            if kind == BOX:  # a box's corners bound it tighter than its sphere (long walls)
                u_lo, u_hi, v_lo, v_hi = _box_tangent_range(cu, cv, cf, lk, geom_size[g],
                                                            u_lo, u_hi, v_lo, v_hi)
            col0, col1 = _span(u_columns, u_lo, u_hi)
            first, last = _span(v_ascending, v_lo, v_hi)
            row0, row1 = height - 1 - last, height - 1 - first
        for row in range(row0, row1 + 1):
            v = v_rows[row]
            for col in range(col0, col1 + 1):
                u = u_columns[col]
                i = row * width + col
                best = out[i]
                ww = ww_px[i]
                if kind != PLANE:
                    # Bounding sphere: skip the geom unless the ray passes within its radius,
                    # and could hit it before the best hit so far.
                    proj = cu * u + cv * v + cf
                    miss2 = cu * cu + cv * cv + cf * cf - proj * proj / ww
                    if miss2 > r * r:
                        continue
                    if proj / ww - r / length_px[i] > best:
                        continue
                ox, oy, oz = lk[0], lk[1], lk[2]
                dx = u * lk[3] + v * lk[6] + lk[9]
                dy = u * lk[4] + v * lk[7] + lk[10]
                dz = u * lk[5] + v * lk[8] + lk[11]
                if kind == BOX:
                    t = _ray_box(ox, oy, oz, dx, dy, dz, geom_size[g, 0], geom_size[g, 1],
                                 geom_size[g, 2])
                elif kind == PLANE:
                    t = -oz / dz if dz < 0.0 and oz > 0.0 else math.inf
                elif kind == SPHERE:
                    t = _ray_sphere(ox, oy, oz, dx, dy, dz, geom_size[g, 0])
                elif kind == CAPSULE:
                    t = _ray_capsule(ox, oy, oz, dx, dy, dz, geom_size[g, 0], geom_size[g, 1])
                else:
                    t = math.inf
                if t < best:
                    out[i] = t
