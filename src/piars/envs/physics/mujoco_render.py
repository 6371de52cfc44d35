"""Rendering the MuJoCo world: planar depth by our ray casting, RGB frames and the robot's
pixel mask from MuJoCo's renderer (`MuJoCoRendering`, a part of
`piars.envs.physics.mujoco_world.MuJoCoWorld`)."""

from __future__ import annotations

import math

# MUJOCO_GL: the package's __init__ chose EGL before this import if there is no display.
import mujoco
import numpy as np

import piars.envs.physics.raycast as raycast
from piars.envs.physics.mujoco_gl import headless_gl_problem
from piars.envs.physics.world import DepthView


class MuJoCoRendering:
    """The sensors and pictures of `MuJoCoWorld`."""

    def _ray_grid(self, view: DepthView) -> tuple[np.ndarray, np.ndarray]:
        """The camera-frame ray tangents of the pixel centres: u per column (x right,
        ascending) and v per row (y up, row 0 at the top as OpenGL's read-back flipped)."""
        key = (view.horizontal_fov_deg, view.vertical_fov_deg, view.width_px, view.height_px)
        grid = self._ray_cache.get(key)
        if grid is None:
            tx = math.tan(math.radians(view.horizontal_fov_deg) / 2.0)
            ty = math.tan(math.radians(view.vertical_fov_deg) / 2.0)
            u = (2.0 * (np.arange(view.width_px) + 0.5) / view.width_px - 1.0) * tx
            v = (1.0 - 2.0 * (np.arange(view.height_px) + 0.5) / view.height_px) * ty
            grid = (u, v)
            self._ray_cache[key] = grid
        return grid

    def depth_image(self, view: DepthView) -> np.ndarray:
        """Planar depth by ray casting: `raycast.planar_depth` (numba) over the geoms in front
        of the camera; `piars.envs.physics.multiray` is MuJoCo's own, slower, equivalent."""
        forward = np.asarray(view.forward_world, dtype=np.float64)
        up = np.asarray(view.up_world, dtype=np.float64)
        f, u = forward.tolist(), up.tolist()  # right = forward x up, without np.cross's cost
        right = np.array([f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2],
                          f[0] * u[1] - f[1] * u[0]])
        geoms = self._seen_geoms if view.sees_robot else self._terrain_geoms
        m, d = self.model, self.data
        out = np.empty(view.width_px * view.height_px, dtype=np.float64)
        u_columns, v_rows = self._ray_grid(view)
        raycast.planar_depth(np.asarray(view.eye_world, dtype=np.float64), u_columns, v_rows,
                             right, up, forward, m.geom_type[geoms],
                             d.geom_xpos[geoms], d.geom_xmat[geoms], m.geom_size[geoms],
                             m.geom_rbound[geoms], float(view.far_m), out)
        return out.reshape(view.height_px, view.width_px).astype(np.float32)

    def _update_render_scene(self, eye_world, target_world, up_world, fov_deg: float,
                             width_px: int, height_px: int) -> mujoco.Renderer:
        model, data = self._video.posed(self._spec, self.model, self.data)
        if self._renderer is None or self._renderer.width != width_px or (
                self._renderer.height != height_px) or self._renderer_model is not model:
            if self._renderer is not None:
                self._renderer.close()
            # the backend mujoco chose at its import, which MUJOCO_GL set later cannot change
            problem = headless_gl_problem(getattr(getattr(mujoco, "GLContext", None),
                                                  "__module__", ""))
            if problem:
                raise RuntimeError(problem)
            self._renderer = mujoco.Renderer(model, height_px, width_px)
            self._renderer_model = model
        cam = mujoco.MjvCamera()
        eye = np.asarray(eye_world, dtype=np.float64)
        target = np.asarray(target_world, dtype=np.float64)
        offset = eye - target
        cam.lookat[:] = target
        cam.distance = float(np.linalg.norm(offset))
        if np.hypot(offset[0], offset[1]) < 1e-6 * cam.distance:
            # Straight down (or up): the azimuth then sets where the image's top points.
            up = np.asarray(up_world, dtype=np.float64)
            cam.azimuth = math.degrees(math.atan2(up[1], up[0]))
        else:
            cam.azimuth = math.degrees(math.atan2(-offset[1], -offset[0]))
        cam.elevation = math.degrees(math.asin(-offset[2] / cam.distance))
        model.vis.global_.fovy = fov_deg
        self._renderer.update_scene(data, cam, self._video.option)
        return self._renderer

    def render_rgb(self, eye_world, target_world, up_world, fov_deg: float, width_px: int,
                   height_px: int) -> np.ndarray:
        renderer = self._update_render_scene(eye_world, target_world, up_world, fov_deg,
                                             width_px, height_px)
        return renderer.render().copy()

    def robot_pixel_mask(self, eye_world, target_world, up_world, fov_deg: float,
                         width_px: int, height_px: int) -> np.ndarray:
        renderer = self._update_render_scene(eye_world, target_world, up_world, fov_deg,
                                             width_px, height_px)
        renderer.enable_segmentation_rendering()
        try:
            seg = renderer.render()  # (H, W, 2): object id, object type
        finally:
            renderer.disable_segmentation_rendering()
        ids, types = seg[..., 0], seg[..., 1]
        robot_geoms = np.flatnonzero(np.isin(self._renderer_model.geom_bodyid,
                                             self._robot_bodies))
        return (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(ids, robot_geoms)
