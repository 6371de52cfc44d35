"""CPU cost of a video frame (`env.render()`), optionally of two source trees in alternation.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/render_speed.py
    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/render_speed.py --trees OLD/src src --rounds 4

Steps a task a few policy steps (action 0, seed 0), then times `--frames` calls of
`env.render()` (the 480x360 video frame with its depth insets and markers) and, apart, the
episode's first frame (which builds the renderer, and on MuJoCo the videos' model). With
`--trees`, each round runs one child process per tree, in alternating order, so a slow stretch
of a shared machine falls on both; it prints each tree's median and their ratio per engine.
    RESULT tree=<path> engine=<name> task=<id> frame_ms=<median CPU ms> first_frame_s=<s>
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time


def measure(task: str, engine: str, frames: int) -> dict[str, float]:
    import gymnasium as gym
    import numpy as np

    import piars  # noqa: F401  (registers the tasks)

    env = gym.make(task, render_mode="rgb_array", engine=engine)
    try:
        env.reset(seed=0)
        zero = np.zeros(env.action_space.shape, dtype=np.float32)
        for _ in range(5):
            env.step(zero)
        t0 = time.process_time()
        env.render()
        first_s = time.process_time() - t0
        t0 = time.process_time()
        for _ in range(frames):
            env.render()
        frame_ms = 1000 * (time.process_time() - t0) / frames
    finally:
        env.close()
    return {"frame_ms": frame_ms, "first_frame_s": first_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="piars/UnevenSteppingStones-v0")
    parser.add_argument("--engines", nargs="+", default=["mujoco", "pybullet"])
    parser.add_argument("--frames", type=int, default=40, help="timed frames per process")
    parser.add_argument("--trees", nargs="+", help="source trees (PYTHONPATH) to compare")
    parser.add_argument("--rounds", type=int, default=3, help="child processes per tree")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child or not args.trees:
        for engine in args.engines:
            result = measure(args.task, engine, args.frames)
            if args.child:
                print(json.dumps({"engine": engine, **result}))
            else:
                print(f"RESULT engine={engine} task={args.task} "
                      f"frame_ms={result['frame_ms']:.2f} "
                      f"first_frame_s={result['first_frame_s']:.3f}")
        return
    results: dict[tuple[str, str], list[dict[str, float]]] = {}
    for r in range(args.rounds):
        order = args.trees if r % 2 == 0 else args.trees[::-1]
        for tree in order:
            env = {**os.environ, "PYTHONPATH": os.path.abspath(tree)}
            out = subprocess.run([sys.executable, __file__, "--child", "--task", args.task,
                                  "--frames", str(args.frames), "--engines", *args.engines],
                                 env=env, check=True, capture_output=True, text=True).stdout
            for line in out.splitlines():
                if line.startswith("{"):
                    row = json.loads(line)
                    results.setdefault((tree, row["engine"]), []).append(row)
    for engine in args.engines:
        medians = {}
        for tree in args.trees:
            rows = results[(tree, engine)]
            medians[tree] = statistics.median(r["frame_ms"] for r in rows)
            first = statistics.median(r["first_frame_s"] for r in rows)
            each = ", ".join(f"{r['frame_ms']:.2f}" for r in rows)
            print(f"RESULT tree={tree} engine={engine} task={args.task} "
                  f"frame_ms={medians[tree]:.2f} first_frame_s={first:.3f} (rounds: {each})")
        if len(args.trees) == 2:
            a, b = args.trees
            print(f"RATIO engine={engine} {b} / {a} = {medians[b] / medians[a]:.2f}")


if __name__ == "__main__":
    main()
