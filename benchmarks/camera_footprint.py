"""Each camera's ground footprint, per camera layout: where its rays meet flat ground.

    python benchmarks/camera_footprint.py

For every layout of `piars.envs.sensors.cameras.CAMERA_LAYOUTS` (and the navigation camera),
the base is put level at the nominal height, measured as the mean base height over the last
second of 3 s of walking with action 0 on flat ground (MuJoCo), and every pixel ray of both
cameras is met with the ground plane z = 0 within the camera's range. Prints one line per
camera: the x range (base frame, metres ahead of the base) and the y range (left positive) of
the footprint, and the y range at its near and far edges. The robot's own legs, which hide
part of the belly camera's view (and of a front camera pitched past 60 deg), are not drawn here.
"""

from __future__ import annotations

import argparse
import math

from piars.runtime.threads import limit_threads

limit_threads()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import piars  # noqa: E402,F401
from piars.envs.sensors.cameras import CAMERA_LAYOUTS, DepthCamera, default_cameras  # noqa: E402


def nominal_base_height_m(seconds: float = 3.0) -> float:
    env = gym.make("piars/FlatGround-v0", randomize_dynamics=False)
    env.reset(seed=0)
    heights = []
    for step in range(int(round(seconds / 0.05))):
        _, _, terminated, truncated, info = env.step(np.zeros(20))
        if step * 0.05 >= seconds - 1.0:
            heights.append(float(info["base_position"][2]))
        if terminated or truncated:
            break
    env.close()
    return float(np.mean(heights))


def footprint(camera: DepthCamera, base_height_m: float) -> dict[str, tuple[float, float]]:
    """Ranges of the ground points the pixel rays hit, base level at (0, 0, base_height_m)."""
    c = camera.config
    eye, forward, up = camera.pose_world(np.array([0.0, 0.0, base_height_m]),
                                         np.array([0.0, 0.0, 0.0, 1.0]))
    right = np.cross(forward, up)
    tx = math.tan(math.radians(c.horizontal_fov_deg) / 2.0)
    ty = math.tan(math.radians(c.vertical_fov_deg) / 2.0)
    u = (2.0 * (np.arange(c.render_width_px) + 0.5) / c.render_width_px - 1.0) * tx
    v = (1.0 - 2.0 * (np.arange(c.render_height_px) + 0.5) / c.render_height_px) * ty
    uu, vv = np.meshgrid(u, v)
    rays = uu[..., None] * right + vv[..., None] * up + forward  # unit forward component
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(rays[..., 2] < 0.0, -eye[2] / rays[..., 2], np.inf)
    hit = (t >= c.near_m) & (t <= c.far_m)
    points = eye + t[..., None] * rays
    x, y = points[..., 0][hit], points[..., 1][hit]
    near = hit & np.isclose(points[..., 0], x.min(), atol=0.02)
    far = hit & np.isclose(points[..., 0], x.max(), atol=0.05)
    return {"x": (float(x.min()), float(x.max())), "y": (float(y.min()), float(y.max())),
            "y_near": (float(points[..., 1][near].min()), float(points[..., 1][near].max())),
            "y_far": (float(points[..., 1][far].min()), float(points[..., 1][far].max()))}


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    height = nominal_base_height_m()
    print(f"nominal base height {height:.3f} m (action 0, flat ground, MuJoCo)")
    setups = [(name, default_cameras(layout=name)) for name in CAMERA_LAYOUTS]
    setups.append(("navigation", default_cameras(navigation=True)))
    for name, cameras in setups:
        for camera in cameras:
            f = footprint(camera, height)
            print(f"FOOTPRINT layout={name} camera={camera.name} "
                  f"pitch_deg={math.degrees(camera.config.pitch_down_rad):.0f} "
                  f"x_m=[{f['x'][0]:.2f}, {f['x'][1]:.2f}] y_m=[{f['y'][0]:.2f}, {f['y'][1]:.2f}] "
                  f"y_at_near_edge_m=[{f['y_near'][0]:.2f}, {f['y_near'][1]:.2f}] "
                  f"y_at_far_edge_m=[{f['y_far'][0]:.2f}, {f['y_far'][1]:.2f}]", flush=True)


if __name__ == "__main__":
    main()
