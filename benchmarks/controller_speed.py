"""Speed of the Laikago + locomotion controller on one core (action 0, flat ground).

Prints simulated seconds per wall second, the share of the wall time spent in each part
(physics, MPC build, QP solve, swing + IK, estimation, the rest of the controller: motor model,
state reads, stance torques), the MPC build + solve median, and the ratio of the whole loop's
cost to bare physics stepping (stepSimulation alone, same world and settings).

    OPENBLAS_NUM_THREADS=1 python benchmarks/controller_speed.py --seconds 20
    OPENBLAS_NUM_THREADS=1 python benchmarks/controller_speed.py --physics-sweep

Goals: >= 3x real time per core; MPC build + solve <= 0.6 ms median.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import time
from dataclasses import replace

import numpy as np
import pybullet

from piars.envs.flat_ground import make_flat_ground
from piars.envs.locomotion_env import LocomotionEnvConfig
from piars.envs.robot.laikago import PhysicsSettings


def run_controller(seconds: float, physics: PhysicsSettings, seed: int = 0) -> dict:
    env = make_flat_ground(time_limit_s=seconds + 1.0, randomize_dynamics=False,
                           config=LocomotionEnvConfig(physics=physics))
    env.reset(seed=seed)
    ctrl = env.controller
    ctrl.profile = True
    rng = np.random.default_rng(seed)
    client = env.client
    steps = int(round(seconds / physics.time_step_s))
    ctrl.set_action(np.zeros(20))
    physics_s = 0.0
    failure = None
    start = time.perf_counter()
    for _ in range(steps):
        failure = ctrl.step_physics(rng)
        if failure is not None:
            break
        t0 = time.perf_counter()
        pybullet.stepSimulation(physicsClientId=client)
        physics_s += time.perf_counter() - t0
    total_s = time.perf_counter() - start
    timings = ctrl.timings
    height = float(env.robot.base_position_world[2])
    x = float(env.robot.base_position_world[0])
    # Bare physics: the same world, stepSimulation alone (the last torques stay applied).
    # The fastest of several bursts, so that other processes on the machine count less.
    bursts = []
    walking_state = pybullet.saveState(physicsClientId=client)
    for _ in range(8):
        pybullet.restoreState(walking_state, physicsClientId=client)
        t0 = time.perf_counter()
        for _ in range(250):
            pybullet.stepSimulation(physicsClientId=client)
        bursts.append((time.perf_counter() - t0) / 250)
    bare_s = min(bursts) * steps
    env.close()
    mpc = np.asarray(timings.mpc_times_s)
    return dict(
        sim_s=steps * physics.time_step_s, wall_s=total_s, physics_s=physics_s, bare_s=bare_s,
        estimation_s=timings.estimation_s, mpc_build_s=timings.mpc_build_s,
        mpc_solve_s=timings.mpc_solve_s, swing_ik_s=timings.swing_ik_s,
        stance_s=timings.stance_s, mpc_calls=timings.mpc_calls,
        mpc_median_ms=float(np.median(mpc) * 1e3) if mpc.size else float("nan"),
        mpc_p95_ms=float(np.percentile(mpc, 95) * 1e3) if mpc.size else float("nan"),
        failure=failure, final_height_m=height, distance_m=x)


def report(r: dict) -> None:
    wall = r["wall_s"]
    parts = {
        "physics (stepSimulation)": r["physics_s"],
        "MPC build": r["mpc_build_s"],
        "QP solve": r["mpc_solve_s"],
        "swing + IK": r["swing_ik_s"],
        "estimation (sensors, KF, gait)": r["estimation_s"],
        "stance torques": r["stance_s"],
    }
    rest = wall - sum(parts.values())
    parts["rest (motor model, state reads, loop)"] = rest
    print(f"simulated {r['sim_s']:.1f} s in {wall:.2f} s wall: "
          f"{r['sim_s'] / wall:.2f} simulated s per wall s")
    for name, value in parts.items():
        print(f"  {name:40s} {value:7.3f} s  {100 * value / wall:5.1f} %")
    print(f"  MPC calls {r['mpc_calls']}, build + solve median {r['mpc_median_ms']:.3f} ms, "
          f"p95 {r['mpc_p95_ms']:.3f} ms")
    print(f"bare physics for the same simulated time: {r['bare_s']:.2f} s "
          f"({r['sim_s'] / r['bare_s']:.2f}x real time); whole loop / bare physics = "
          f"{wall / r['bare_s']:.2f}")
    print(f"walked {r['distance_m']:.2f} m, final base height {r['final_height_m']:.3f} m, "
          f"failure: {r['failure']}")


def physics_sweep(rounds: int = 12) -> None:
    """Bare stepSimulation speed mid-walk per setting, interleaved so load hits all alike."""
    settings = [(sc, it, cone) for sc in (True, False) for it in (50, 20, 10, 5)
                for cone in (True, False)]
    worlds = []
    for self_collision, iterations, cone in settings:
        physics = replace(PhysicsSettings(), self_collision=self_collision,
                          solver_iterations=iterations, cone_friction=cone)
        env = make_flat_ground(randomize_dynamics=False,
                               config=LocomotionEnvConfig(physics=physics))
        env.reset(seed=0)
        for _ in range(20):  # 1 s into the walk
            env.step(np.zeros(20))
        worlds.append((env, pybullet.saveState(physicsClientId=env.client)))
    best = [float("inf")] * len(worlds)
    for _ in range(rounds):
        for i, (env, state) in enumerate(worlds):
            pybullet.restoreState(state, physicsClientId=env.client)
            t0 = time.perf_counter()
            for _ in range(200):
                pybullet.stepSimulation(physicsClientId=env.client)
            best[i] = min(best[i], (time.perf_counter() - t0) / 200)
    print("self_collision  solver_iterations  cone_friction  steps/s (fastest of the bursts)")
    for (self_collision, iterations, cone), step_s in zip(settings, best, strict=True):
        print(f"{self_collision!s:14s}  {iterations:17d}  {cone!s:13s}  {1.0 / step_s:8.0f}")
    for env, _ in worlds:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--physics-sweep", action="store_true",
                        help="bare physics speed per self-collision / solver-iteration "
                             "setting (walking quality: benchmarks/command_tracking.py)")
    args = parser.parse_args()
    if args.physics_sweep:
        physics_sweep()
    else:
        report(run_controller(args.seconds, PhysicsSettings()))


if __name__ == "__main__":
    main()
