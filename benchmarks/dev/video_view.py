"""How much of the robot the video camera shows, against the chase camera (docs/TASKS.md, Videos).

    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/video_view.py [--seeds 0 4 7] [--steps 20]

For each seed of each task: reset, take ``--steps`` policy steps of action 0, then count the
robot's pixels (PyBullet's segmentation mask) in a 480x360 frame of the chase camera and of the
task's video camera (`piars.envs.rendering.video_view`). ``--frames DIR`` also writes the
rendered video frames as PNG.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from piars.runtime.threads import limit_threads

limit_threads()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import piars  # noqa: E402, F401  (registers the environments)
from piars.envs.rendering import chase_view  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+",
                        default=["IndoorNavigation-v0", "UnevenSteppingStones-v0"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 4, 7])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--frames", type=Path, default=None)
    args = parser.parse_args()
    for task in args.tasks:
        env = gym.make(f"piars/{task}", render_mode="rgb_array")
        base = env.unwrapped
        for seed in args.seeds:
            env.reset(seed=seed)
            for _ in range(args.steps):
                _, _, terminated, truncated, _ = env.step(np.zeros(20, np.float32))
                if terminated or truncated:
                    break
            _, chase = base.camera_image(chase_view(base.robot.base_position_world),
                                         robot_mask=True)
            _, video = base.camera_image(base.video_view(), robot_mask=True)
            print(f"{task:26s} seed {seed:3d}: robot pixels chase {int(chase.sum()):6d}, "
                  f"video view {int(video.sum()):6d}", flush=True)
            if args.frames is not None:
                import cv2  # only for writing the frames

                args.frames.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(args.frames / f"{task}_{seed}.png"), env.render()[..., ::-1])
        env.close()


if __name__ == "__main__":
    main()
