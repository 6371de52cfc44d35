"""MuJoCo's own ray casting of a depth frame (`mujoco.mj_multiRay`): the reference that
`MuJoCoWorld.depth_image`, our compiled ray casting, is checked against (tests/test_cameras.py)
and timed against (benchmarks/dev/depth_speed.py). The environments never call it."""

from __future__ import annotations

import mujoco
import numpy as np

import piars.envs.physics.mujoco_laikago as laikago_model
from piars.envs.physics.mujoco_world import MuJoCoWorld
from piars.envs.physics.world import DepthView

_NO_HIT = -1
_ALL_GROUPS = np.ones(6, dtype=np.uint8)
_TERRAIN_GROUPS = np.zeros(6, dtype=np.uint8)
_TERRAIN_GROUPS[laikago_model.TERRAIN_GEOM_GROUP] = 1


def depth_image_multiray(world: MuJoCoWorld, view: DepthView) -> np.ndarray:
    """The planar depth image `world.depth_image(view)` gives, from `mujoco.mj_multiRay`."""
    forward = np.asarray(view.forward_world, dtype=np.float64)
    up = np.asarray(view.up_world, dtype=np.float64)
    right = np.cross(forward, up)
    # camera-frame directions (x right, y up, z forward) scaled to a forward component of 1,
    # so that a ray's hit distance is the planar depth
    u, v = world._ray_grid(view)  # the pixel grid depth_image casts, from its cache
    uu, vv = np.meshgrid(u, v)
    rays = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1)
    vec = rays @ np.stack([right, up, forward])  # (N, 3) world directions
    n = vec.shape[0]
    geom = np.empty(n, dtype=np.int32)
    dist = np.empty(n, dtype=np.float64)
    groups = _ALL_GROUPS if view.sees_robot else _TERRAIN_GROUPS
    mujoco.mj_multiRay(world.model, world.data, np.asarray(view.eye_world, dtype=np.float64),
                       vec.ravel(), groups, 1, -1, geom, dist, None, n,
                       view.far_m * float(np.linalg.norm(vec, axis=1).max()))
    depth = np.where((geom == _NO_HIT) | (dist > view.far_m) | (dist < 0.0), view.far_m, dist)
    return depth.reshape(view.height_px, view.width_px).astype(np.float32)
