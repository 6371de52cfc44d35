"""Bare PyBullet stepping speed per physics setting (docs/BENCHMARKS.md, "Physics settings").

For each combination of self-collision, solver iterations and friction cone, a flat-ground
environment on PyBullet walks 1 s at action 0 (so that the feet are in their walking
contacts), then ``stepSimulation`` alone is timed in bursts of ``--burst`` steps, in thread CPU
time (so time spent descheduled on a shared machine does not count). Bursts of all settings
are interleaved, ``--rounds`` rounds, and the fastest burst of each setting is reported, so
that what load remains (caches, frequency) hits every setting alike; compare the rows as
ratios within one run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/pybullet_physics_sweep.py
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import itertools
import time
from dataclasses import replace

import numpy as np
import pybullet

from piars.envs.locomotion_env import LocomotionEnv, LocomotionEnvConfig
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.scene import FlatScene
from piars.envs.task_interface import ForwardTask

CHOSEN = PhysicsSettings()  # the defaults: self-collision off, 20 iterations, Bullet's pyramid


def walking_env(physics: PhysicsSettings) -> LocomotionEnv:
    config = replace(LocomotionEnvConfig(), physics=physics, time_limit_s=60.0)
    env = LocomotionEnv(FlatScene(), ForwardTask(), config=config, engine="pybullet")
    env.reset(seed=0)
    for _ in range(int(round(1.0 / config.policy_dt_s))):
        env.step(np.zeros(env.action_space.shape, np.float32))
    return env


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--burst", type=int, default=200, help="stepSimulation calls per burst")
    p.add_argument("--rounds", type=int, default=12)
    p.add_argument("--solver-iterations", type=int, nargs="+", default=[50, 20, 10, 5])
    args = p.parse_args()
    settings = [replace(CHOSEN, self_collision=collide, solver_iterations=iterations,
                        friction_cone="cone" if cone else "pyramid")
                for collide, iterations, cone in itertools.product(
                    (True, False), args.solver_iterations, (True, False))]
    envs = [walking_env(s) for s in settings]
    best = [float("inf")] * len(settings)
    for _ in range(args.rounds):
        for k, env in enumerate(envs):
            client = env.world.client
            start = time.thread_time()
            for _ in range(args.burst):
                pybullet.stepSimulation(physicsClientId=client)
            best[k] = min(best[k], time.thread_time() - start)
    print(f"load average {os.getloadavg()[0]:.1f}; fastest of {args.rounds} bursts of "
          f"{args.burst} steps per setting, thread CPU time")
    print("| self-collision | solver iterations | cone friction | steps per CPU s |")
    print("|---|---|---|---|")
    for s, seconds in zip(settings, best, strict=True):
        chosen = " (chosen)" if s == replace(CHOSEN, friction_cone="pyramid") else ""
        print(f"| {'on' if s.self_collision else 'off'} | {s.solver_iterations} | "
              f"{'on' if s.friction_cone == 'cone' else 'off'}{chosen} | "
              f"{args.burst / seconds:,.0f} |")
    for env in envs:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
