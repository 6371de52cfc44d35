"""Speed of the task environments on one core, both cameras on.

    OPENBLAS_NUM_THREADS=1 python benchmarks/env_speed.py --steps 300

Per task: policy steps per second, simulated seconds per wall second (goal: >= 2 per core),
and the split of the step time into physics (``stepSimulation``), control (the controller's
physics-step work: estimation, MPC, swing legs, motor model), scene update (moving platforms),
camera rendering, the depth pipeline (noise + in-painting + down-sampling) and the rest
(observation, task, bookkeeping). Resets are timed apart. The policy is action 0; an episode
that ends is reset and the clock stops during the reset.
"""

from __future__ import annotations

import argparse
import time

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402
import pybullet  # noqa: E402

from piars.envs import tasks  # noqa: E402
from piars.envs.control.controller import LocomotionController  # noqa: E402

TASKS = {
    "UnevenSteppingStones-v0": tasks.make_uneven_stepping_stones,
    "QuincuncialPiles-v0": tasks.make_quincuncial_piles,
    "MovingPlatforms-v0": tasks.make_moving_platforms,
    "IndoorNavigation-v0": tasks.make_indoor_navigation,
    "EasySteppingStones-v0": tasks.make_easy_stepping_stones,
    "FourStoneCourse-v0": tasks.make_four_stone_course,
}


class Timers:
    def __init__(self) -> None:
        self.totals: dict[str, float] = {}

    def wrap(self, name: str, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.totals[name] = self.totals.get(name, 0.0) + time.perf_counter() - t0
        return timed


def measure(make, steps: int, seed: int) -> dict:
    timers = Timers()
    # Instrument the shared pieces in this process only (a benchmark, not library behaviour).
    original_step = pybullet.stepSimulation
    original_control = LocomotionController.step_physics
    pybullet.stepSimulation = timers.wrap("physics", original_step)
    LocomotionController.step_physics = timers.wrap("control", original_control)
    try:
        env = make()
        env.scene.update = timers.wrap("scene_update", env.scene.update)
        for camera in env.cameras:
            camera.render_depth_m = timers.wrap("camera_render", camera.render_depth_m)
            camera.process = timers.wrap("depth_pipeline", camera.process)
        action = np.zeros(20)
        reset_s, resets = 0.0, 0
        t0 = time.perf_counter()
        env.reset(seed=seed)
        reset_s += time.perf_counter() - t0
        resets += 1
        timers.totals.clear()
        step_s, sim_s = 0.0, 0.0
        for _ in range(steps):
            t0 = time.perf_counter()
            _, _, terminated, truncated, info = env.step(action)
            step_s += time.perf_counter() - t0
            sim_s += env.config.policy_dt_s
            if terminated or truncated:
                saved = dict(timers.totals)
                t0 = time.perf_counter()
                env.reset()
                reset_s += time.perf_counter() - t0
                resets += 1
                timers.totals = saved  # reset work is reported apart
        env.close()
    finally:
        pybullet.stepSimulation = original_step
        LocomotionController.step_physics = original_control
    split = {k: v / step_s for k, v in timers.totals.items()}
    split["other"] = 1.0 - sum(split.values())
    return {"steps_per_s": steps / step_s, "sim_per_wall": sim_s / step_s,
            "reset_s": reset_s / resets, "split": split}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tasks", nargs="*", default=list(TASKS)[:4], choices=list(TASKS))
    args = parser.parse_args()
    order = ("physics", "control", "scene_update", "camera_render", "depth_pipeline", "other")
    print(f"{'task':24s} {'steps/s':>8s} {'sim s/wall s':>12s} {'reset s':>8s}  split of step "
          f"time: " + ", ".join(order))
    for name in args.tasks:
        r = measure(TASKS[name], args.steps, args.seed)
        split = "  ".join(f"{k} {100 * r['split'].get(k, 0.0):4.1f}%" for k in order)
        print(f"{name:24s} {r['steps_per_s']:8.1f} {r['sim_per_wall']:12.2f} "
              f"{r['reset_s']:8.2f}  {split}", flush=True)


if __name__ == "__main__":
    main()
