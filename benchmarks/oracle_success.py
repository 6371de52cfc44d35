"""Solvability check: success rate of the scripted oracle against action 0, per engine.

    OPENBLAS_NUM_THREADS=1 python benchmarks/oracle_success.py --episodes 50 --engine mujoco

Runs each policy on each course for N episodes (seeds 0..N-1, the same terrains for both
policies and both engines) and prints the success rate, the mean final x, the termination
reasons and the mean episode length, then one line per course, engine and policy:
    RESULT course=<id> engine=<name> policy=<oracle|action0> success=<x> mean_final_x=<m>
        cpu_s_per_sim_s=<x>
(the last on the same line: CPU seconds of this process per simulated second).
Dynamics randomisation stays on (the training default); the cameras are off, since neither
policy looks at them. `--friction-cone pyramid|cone` overrides each engine's default
(`PhysicsSettings.friction_cone`: MuJoCo's elliptic cone, Bullet's pyramid). Goal
(issue 15): the oracle crosses uneven stepping stones in at least 90 % of 50 courses on MuJoCo.
"""

from __future__ import annotations

import argparse
import collections
import time
from dataclasses import replace

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402

from piars.envs import paper_tasks  # noqa: E402
from piars.envs.locomotion_env import LocomotionEnvConfig  # noqa: E402
from piars.envs.oracle import SteppingStoneOracle  # noqa: E402
from piars.envs.physics import ENGINES  # noqa: E402
from piars.envs.physics.settings import PhysicsSettings  # noqa: E402

COURSES = {
    "piars/UnevenSteppingStones-v0": paper_tasks.make_uneven_stepping_stones,
    "piars/FourStoneCourse-v0": paper_tasks.make_four_stone_course,
    "piars/EasySteppingStones-v0": paper_tasks.make_easy_stepping_stones,
}


def run(make, policy, episodes: int, seed0: int, engine: str, verbose: bool = False,
        friction_cone: str | None = None, time_step_s: float | None = None) -> dict:
    physics = PhysicsSettings(friction_cone=friction_cone, time_step_s=time_step_s)
    config = replace(LocomotionEnvConfig(), physics=physics)
    env = make(cameras=False, engine=engine, config=config)
    reasons: collections.Counter = collections.Counter()
    successes, distances, lengths = 0, [], []
    cpu0 = time.process_time()
    for episode in range(episodes):
        env.reset(seed=seed0 + episode)
        while True:
            action = policy(env)
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        successes += bool(info["success"])
        distances.append(float(info["base_position"][0]))
        lengths.append(float(info["time_s"]))
        reasons[info["termination_reason"]] += 1
        if verbose:
            print(f"  seed {seed0 + episode}: {info['termination_reason']} at "
                  f"{info['time_s']:.1f} s, x {distances[-1]:.2f} m", flush=True)
    cpu_s = time.process_time() - cpu0
    env.close()
    return {"success_rate": successes / episodes, "mean_x_m": float(np.mean(distances)),
            "mean_length_s": float(np.mean(lengths)), "reasons": dict(reasons),
            "cpu_s_per_sim_s": cpu_s / float(np.sum(lengths))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--courses", nargs="*", default=["piars/UnevenSteppingStones-v0",
                                                         "piars/FourStoneCourse-v0"],
                        choices=sorted(COURSES))
    parser.add_argument("--engine", nargs="+", default=["mujoco"], choices=ENGINES,
                        help="one or more engines, run on the same seeds")
    parser.add_argument("--policies", nargs="+", default=["oracle", "action0"],
                        choices=["oracle", "action0"])
    parser.add_argument("--verbose", action="store_true", help="a line per episode")
    parser.add_argument("--friction-cone", choices=["pyramid", "cone"], default=None,
                        help="default: the engine's (MuJoCo elliptic cone, Bullet pyramid)")
    parser.add_argument("--time-step-s", type=float, default=None,
                        help="physics time step (default: the engine's, ENGINE_TIME_STEP_S)")
    args = parser.parse_args()
    oracle = SteppingStoneOracle()
    policies = {"oracle": oracle.act, "action0": lambda env: np.zeros(20)}
    for course in args.courses:
        for engine in args.engine:
            for name in args.policies:
                t0 = time.perf_counter()
                result = run(COURSES[course], policies[name], args.episodes, args.seed, engine,
                             args.verbose, args.friction_cone, args.time_step_s)
                print(f"{course:30s} {engine:8s} {name:7s} episodes {args.episodes:3d}  success "
                      f"{result['success_rate']:.2f}  mean final x {result['mean_x_m']:.2f} m  "
                      f"mean length {result['mean_length_s']:.1f} s  reasons "
                      f"{result['reasons']}  ({time.perf_counter() - t0:.0f} s)", flush=True)
                print(f"RESULT course={course} engine={engine} policy={name} "
                      f"success={result['success_rate']:.3f} "
                      f"mean_final_x={result['mean_x_m']:.3f} "
                      f"cpu_s_per_sim_s={result['cpu_s_per_sim_s']:.3f}", flush=True)


if __name__ == "__main__":
    main()
