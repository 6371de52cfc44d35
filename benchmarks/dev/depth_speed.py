"""Cost of the depth pipeline and of one camera render.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/depth_speed.py

Prints milliseconds per call (median of repeats) of `process_depth` on a real-size 640x480 frame
and on the 64x48 render, with about 2% missing pixels, of the sensor-noise model, and of one
frame of each camera with the robot standing at the start of each task, per engine (PyBullet's
TinyRenderer; on MuJoCo our ray casting, `piars.envs.physics.raycast`, and for comparison
MuJoCo's own `mj_multiRay`):
    RESULT task=<id> engine=<name> camera=<name> render_ms=<x> [multiray_ms=<x>]
"""

from __future__ import annotations

import argparse
import statistics
import time

from piars.runtime.threads import limit_threads

limit_threads()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from piars.envs import task_versions  # noqa: E402  (and registers the tasks)
from piars.envs.depth import DepthNoiseParams, DepthRange, add_sensor_noise, process_depth  # noqa: E402
from piars.envs.physics import ENGINES  # noqa: E402
from piars.envs.physics.multiray import depth_image_multiray  # noqa: E402

# the newest version of each task (its current camera layout)
TASKS = [
    task_versions(task)[-1]
    for task in ("UnevenSteppingStones", "QuincuncialPiles", "MovingPlatforms", "IndoorNavigation")
]


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=TASKS)
    parser.add_argument("--engines", nargs="+", default=list(ENGINES), choices=ENGINES)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    depth_range = DepthRange(0.2, 3.0)
    for height, width in ((480, 640), (48, 64)):
        frame = rng.uniform(0.4, 2.5, (height, width)).astype(np.float32)
        holes = add_sensor_noise(
            frame, rng, DepthNoiseParams(dropout_probability=0.02, edge_dropout_probability=0.0)
        )
        print(
            f"process_depth {width}x{height}, {100 * np.mean(holes == 0):.1f}% missing: "
            f"{_median_ms(lambda h=holes: process_depth(h, depth_range), 200):.3f} ms"
        )
        noise_ms = _median_ms(
            lambda f=frame: add_sensor_noise(f, rng, DepthNoiseParams(), depth_range), 200
        )
        print(f"add_sensor_noise {width}x{height}: {noise_ms:.3f} ms")
    for task in args.tasks:
        for engine in args.engines:
            env = gym.make(task, engine=engine, randomize_dynamics=False).unwrapped
            env.reset(seed=0)
            world, robot = env.world, env.robot
            for camera in env.cameras:
                ms = _median_ms(
                    lambda c=camera, w=world, r=robot: c.render_depth_m(
                        w, r.base_position_world, r.base_quaternion_xyzw
                    ),
                    args.repeats,
                )
                line = f"RESULT task={task} engine={engine} camera={camera.name} render_ms={ms:.3f}"
                if engine == "mujoco":
                    view = camera.depth_view(
                        *camera.pose_world(robot.base_position_world, robot.base_quaternion_xyzw)
                    )
                    multiray = _median_ms(
                        lambda v=view, w=world: depth_image_multiray(w, v), args.repeats
                    )
                    line += f" multiray_ms={multiray:.3f}"
                print(line, flush=True)
            env.close()


if __name__ == "__main__":
    main()
