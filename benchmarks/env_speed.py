"""Speed of the task environments on one core, both cameras on, per physics engine.

    OPENBLAS_NUM_THREADS=1 python benchmarks/env_speed.py --engines mujoco pybullet --steps 300

Per task and engine: policy steps per second, simulated seconds per wall second and per CPU
second of this process (the second is the fairer one on a shared machine), and the split of the
step time into physics (``PhysicsWorld.advance``: the engine's stepping, and for PyBullet the
Python motor model that runs every physics step), control (the controller updates, every 10 ms),
scene update, camera rendering (``PhysicsWorld.depth_image``), the depth pipeline (noise +
in-painting + down-sampling) and the rest (observation, task, bookkeeping). Resets are timed
apart. The policy is action 0; an episode that ends is reset and the clock stops during the
reset. The engines run in alternating rounds of the same length, so that a change in the
machine's load hits both alike. The ROUNDS line gives each round's own figure: on a shared VM
the same code runs 30-40 % faster or slower from one stretch of seconds to the next.

Lines for scripts:
    RESULT task=<id> engine=<name> policy_steps_per_s=<x> sim_s_per_wall_s=<x> sim_s_per_cpu_s=<x>
    ROUNDS task=<id> engine=<name> sim_s_per_wall_s=<per round, comma-separated> median=<x> max=<x>
    RATIO task=<id> mujoco_over_pybullet=<x> cpu_ratio=<x>
Goals (the speed table of docs/BENCHMARKS.md): ratio >= 3 on every task; >= 10 simulated s
per wall s per core on uneven stepping stones with MuJoCo.
"""

from __future__ import annotations

import argparse
import time

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402

from piars.envs import paper_tasks, registered_camera_layout, task_versions  # noqa: E402
from piars.envs.physics import ENGINES  # noqa: E402

FACTORIES = {
    "UnevenSteppingStones": paper_tasks.make_uneven_stepping_stones,
    "QuincuncialPiles": paper_tasks.make_quincuncial_piles,
    "MovingPlatforms": paper_tasks.make_moving_platforms,
    "IndoorNavigation": paper_tasks.make_indoor_navigation,
    "EasySteppingStones": paper_tasks.make_easy_stepping_stones,
    "FourStoneCourse": paper_tasks.make_four_stone_course,
}


def _maker(env_id: str, factory):
    """The factory with the id's registered camera layout (the other kwargs are the factory's
    defaults, as the id's)."""
    layout = registered_camera_layout(env_id)
    if layout is None:
        return factory
    return lambda **kwargs: factory(camera_layout=layout, **kwargs)


# every registered version of each task, the newest (the default) first
TASKS = {
    env_id: _maker(env_id, factory)
    for name, factory in FACTORIES.items()
    for env_id in reversed(task_versions(name))
}
CURRENT = [task_versions(name)[-1] for name in FACTORIES]
PARTS = ("physics", "control", "scene_update", "camera_render", "depth_pipeline", "other")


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


class TimedEnv:
    """One task environment with timers wrapped around its parts (this process only)."""

    def __init__(self, make, engine: str, seed: int) -> None:
        self.timers = Timers()
        self.env = make(engine=engine)
        self.seed = seed
        self.step_s = self.cpu_s = self.sim_s = self.reset_s = 0.0
        self.steps = self.resets = 0
        self._reset(seed)

    def _instrument(self) -> None:
        env, timers = self.env, self.timers
        world = env.world
        world.advance = timers.wrap("physics", type(world).advance.__get__(world))
        world.depth_image = timers.wrap("camera_render", type(world).depth_image.__get__(world))
        env.scene.update = timers.wrap("scene_update", type(env.scene).update.__get__(env.scene))
        ctrl = env.controller
        ctrl.update = timers.wrap("control", type(ctrl).update.__get__(ctrl))
        for camera in env.cameras:
            camera.process = timers.wrap("depth_pipeline", type(camera).process.__get__(camera))

    def _reset(self, seed=None) -> None:
        saved = dict(self.timers.totals)
        t0 = time.perf_counter()
        self.env.reset(seed=seed)
        self.reset_s += time.perf_counter() - t0
        self.resets += 1
        self.timers.totals = saved  # reset work is reported apart
        self._instrument()  # the controller is new after every reset

    def run(self, steps: int) -> float:
        """Steps on; returns this round's simulated seconds per wall second."""
        action = np.zeros(20)
        env = self.env
        sim0, wall0 = self.sim_s, self.step_s
        for _ in range(steps):
            t0, c0 = time.perf_counter(), time.process_time()
            _, _, terminated, truncated, _ = env.step(action)
            self.step_s += time.perf_counter() - t0
            self.cpu_s += time.process_time() - c0
            self.sim_s += env.config.policy_dt_s
            self.steps += 1
            if terminated or truncated:
                self._reset()
        return (self.sim_s - sim0) / (self.step_s - wall0)

    def result(self) -> dict:
        split = {k: v / self.step_s for k, v in self.timers.totals.items()}
        split["other"] = 1.0 - sum(split.values())
        return {
            "steps_per_s": self.steps / self.step_s,
            "sim_per_wall": self.sim_s / self.step_s,
            "sim_per_cpu": self.sim_s / self.cpu_s,
            "reset_s": self.reset_s / self.resets,
            "split": split,
        }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="policy steps per task and engine")
    parser.add_argument(
        "--rounds", type=int, default=3, help="alternating rounds the steps are split into"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--engines", nargs="+", default=list(ENGINES), choices=ENGINES)
    parser.add_argument(
        "--tasks",
        nargs="*",
        default=CURRENT[:4],
        choices=list(TASKS),
        help="default: the newest version of the first four tasks",
    )
    args = parser.parse_args()
    print(
        f"{'task':30s} {'engine':8s} {'steps/s':>8s} {'sim/wall':>8s} {'sim/cpu':>8s} "
        f"{'reset s':>8s}  split of step time: " + ", ".join(PARTS)
    )
    for name in args.tasks:
        timed = {engine: TimedEnv(TASKS[name], engine, args.seed) for engine in args.engines}
        per_round = max(1, args.steps // args.rounds)
        rounds: dict[str, list[float]] = {engine: [] for engine in args.engines}
        for _ in range(args.rounds):
            for engine in args.engines:
                rounds[engine].append(timed[engine].run(per_round))
        results = {}
        for engine in args.engines:
            r = results[engine] = timed[engine].result()
            timed[engine].env.close()
            split = "  ".join(f"{k} {100 * r['split'].get(k, 0.0):4.1f}%" for k in PARTS)
            print(
                f"{name:30s} {engine:8s} {r['steps_per_s']:8.1f} {r['sim_per_wall']:8.2f} "
                f"{r['sim_per_cpu']:8.2f} {r['reset_s']:8.2f}  {split}",
                flush=True,
            )
        for engine in args.engines:
            r = results[engine]
            print(
                f"RESULT task={name} engine={engine} policy_steps_per_s={r['steps_per_s']:.2f} "
                f"sim_s_per_wall_s={r['sim_per_wall']:.3f} "
                f"sim_s_per_cpu_s={r['sim_per_cpu']:.3f}",
                flush=True,
            )
        for engine in args.engines:
            per = np.array(rounds[engine])
            print(
                f"ROUNDS task={name} engine={engine} sim_s_per_wall_s="
                f"{','.join(f'{x:.2f}' for x in per)} median={np.median(per):.3f} "
                f"max={per.max():.3f}",
                flush=True,
            )
        if {"mujoco", "pybullet"} <= set(results):
            m, p = results["mujoco"], results["pybullet"]
            print(
                f"RATIO task={name} mujoco_over_pybullet="
                f"{m['steps_per_s'] / p['steps_per_s']:.2f} "
                f"cpu_ratio={m['sim_per_cpu'] / p['sim_per_cpu']:.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
