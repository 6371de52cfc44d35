"""Walking quality of the controller under chosen rates and physics settings.

Runs a fixed suite on flat ground without randomisation (action 0, twist +0.2, pitch -0.2,
lateral pushes of 150/250/350 N for 0.1 s at t = 2 s, the fastest forward trot) and prints,
per case: termination reason, mean forward speed, mean pitch and yaw rate over the last two
thirds, and the largest |roll|. With --seeds N it instead walks N randomised seeds of 20 s at
action 0 and prints reason, speed and yaw drift per seed.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/command_tracking.py
    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/command_tracking.py --control-period 5 \
        --mpc-period 10
    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/command_tracking.py --solver-iterations 5
    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/command_tracking.py --seeds 20
    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/command_tracking.py --engine pybullet
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from dataclasses import replace

import numpy as np

from piars.envs.control.controller import ControllerConfig
from piars.envs.locomotion_env import LocomotionEnv, LocomotionEnvConfig
from piars.envs.physics import DEFAULT_ENGINE, ENGINES
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.randomization import DynamicsRandomization
from piars.envs.scene import FlatScene
from piars.envs.task_interface import ForwardTask


class PushScene(FlatScene):
    def __init__(self, force_n=None):
        super().__init__()
        self.force_n = force_n
        self.env = None

    def update(self, world, time_s):
        if self.force_n is not None:
            world.set_base_external_force(self.force_n if 2.0 <= time_s < 2.1 else None)


def run(config: LocomotionEnvConfig, action, seconds, push=None, seed=0,
        engine: str = DEFAULT_ENGINE):
    scene = PushScene(push)
    env = LocomotionEnv(scene, ForwardTask(), config=replace(config, time_limit_s=seconds),
                        engine=engine)
    scene.env = env
    env.reset(seed=seed)
    start = env.robot_state()
    states = []
    t0, cpu0 = time.perf_counter(), time.thread_time()
    while True:
        _, _, terminated, truncated, info = env.step(action)
        states.append(env.robot_state())
        if terminated or truncated:
            break
    wall, cpu = time.perf_counter() - t0, time.thread_time() - cpu0
    env.close()
    late = states[len(states) // 3:]
    t = np.array([s.time_s for s in late])
    yaw = np.unwrap([s.yaw_rad for s in late])
    end = states[-1]
    return dict(
        reason=info["termination_reason"], time_s=end.time_s,
        speed=(end.base_position_world[0] - start.base_position_world[0]) / end.time_s,
        pitch=float(np.mean([s.rpy_rad[1] for s in late])),
        yaw_rate=float(np.polyfit(t, yaw, 1)[0]) if len(t) > 2 else float("nan"),
        max_roll=max(abs(s.rpy_rad[0]) for s in states),
        yaw_drift=abs((end.yaw_rad - start.yaw_rad + np.pi) % (2 * np.pi) - np.pi),
        wall_s=wall, cpu_s=cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--control-period-ms", type=float,
                        default=1e3 * ControllerConfig.control_period_s)
    parser.add_argument("--mpc-period-ms", type=float, default=1e3 * ControllerConfig.mpc_period_s)
    parser.add_argument("--time-step-ms", type=float, default=None,
                        help="physics time step (default: the engine's)")
    parser.add_argument("--solver-iterations", type=int,
                        default=PhysicsSettings.solver_iterations)
    parser.add_argument("--friction-cone", choices=["pyramid", "cone"], default=None,
                        help="default: the engine's (MuJoCo elliptic cone, Bullet pyramid)")
    parser.add_argument("--seeds", type=int, default=0)
    parser.add_argument("--engine", default=DEFAULT_ENGINE, choices=ENGINES)
    args = parser.parse_args()
    config = LocomotionEnvConfig(
        physics=PhysicsSettings(solver_iterations=args.solver_iterations,
                                friction_cone=args.friction_cone,
                                time_step_s=None if args.time_step_ms is None
                                else args.time_step_ms / 1e3),
        controller=ControllerConfig(control_period_s=args.control_period_ms / 1e3,
                                    mpc_period_s=args.mpc_period_ms / 1e3),
        randomization=DynamicsRandomization.off())
    zero = np.zeros(20)
    if args.seeds:
        config = replace(config, randomization=DynamicsRandomization())
        walked = 0
        for seed in range(args.seeds):
            r = run(config, zero, 20.0, seed=seed, engine=args.engine)
            walked += r["reason"] == "time_limit"
            print(f"seed {seed:2d}: {r['reason']:12s} {r['time_s']:5.2f} s  speed "
                  f"{r['speed']:.3f} m/s  yaw drift {r['yaw_drift']:.3f} rad", flush=True)
        print(f"walked 20 s: {walked} of {args.seeds}")
        return
    cases = [("action 0", zero, 5.0, None)]
    twist = zero.copy()
    twist[19] = 1.0
    cases.append(("twist +0.2", twist, 5.0, None))
    pitch = zero.copy()
    pitch[18] = -1.0
    cases.append(("pitch -0.2", pitch, 5.0, None))
    for force in (150.0, 250.0, 350.0):
        cases.append((f"push {force:.0f} N", zero, 6.0, (0.0, force, 0.0)))
    fast = zero.copy()
    fast[[0, 3, 6, 9]] = 1.0
    cases.append(("footholds x +0.1", fast, 5.0, None))
    print(f"engine {args.engine}, physics step "
          f"{1e3 * config.physics.for_engine(args.engine).time_step_s:g} ms, control period "
          f"{args.control_period_ms:g} ms, MPC period {args.mpc_period_ms:g} ms, "
          f"solver iterations {args.solver_iterations}, "
          f"friction cone {args.friction_cone or 'default'}")
    for name, action, seconds, push in cases:
        r = run(config, action, seconds, push, engine=args.engine)
        print(f"{name:18s} {r['reason']:10s} speed {r['speed']:6.3f}  pitch {r['pitch']:6.3f}  "
              f"yaw rate {r['yaw_rate']:6.3f}  max |roll| {r['max_roll']:.3f}  "
              f"wall {r['wall_s']:.1f} s  cpu {r['cpu_s']:.1f} s", flush=True)


if __name__ == "__main__":
    main()
