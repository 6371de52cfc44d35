"""Solvability check (issue 4): success rate of the scripted oracle against action 0.

    OPENBLAS_NUM_THREADS=1 python benchmarks/oracle_success.py --episodes 50

Runs each policy on each course for N episodes (seeds 0..N-1, the same terrains for both
policies) and prints the success rate, the mean distance and the termination reasons.
Dynamics randomisation stays on (the training default); the cameras are off, since neither
policy looks at them.
"""

from __future__ import annotations

import argparse
import collections
import time

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402

from piars.envs import tasks  # noqa: E402
from piars.envs.oracle import SteppingStoneOracle  # noqa: E402

COURSES = {
    "UnevenSteppingStones-v0": tasks.make_uneven_stepping_stones,
    "FourStoneCourse-v0": tasks.make_four_stone_course,
    "EasySteppingStones-v0": tasks.make_easy_stepping_stones,
}


def run(make, policy, episodes: int, seed0: int) -> dict:
    env = make(cameras=False)
    reasons: collections.Counter = collections.Counter()
    successes, distances = 0, []
    for episode in range(episodes):
        env.reset(seed=seed0 + episode)
        while True:
            action = policy(env)
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        successes += bool(info["success"])
        distances.append(float(info["base_position"][0]))
        reasons[info["termination_reason"]] += 1
    env.close()
    return {"success_rate": successes / episodes, "mean_x_m": float(np.mean(distances)),
            "reasons": dict(reasons)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--courses", nargs="*", default=["UnevenSteppingStones-v0",
                                                         "FourStoneCourse-v0"],
                        choices=sorted(COURSES))
    args = parser.parse_args()
    oracle = SteppingStoneOracle()
    policies = {"oracle": oracle.act, "action_0": lambda env: np.zeros(20)}
    for course in args.courses:
        for name, policy in policies.items():
            t0 = time.perf_counter()
            result = run(COURSES[course], policy, args.episodes, args.seed)
            print(f"{course:26s} {name:9s} episodes {args.episodes:3d}  success "
                  f"{result['success_rate']:.2f}  mean final x {result['mean_x_m']:.2f} m  "
                  f"reasons {result['reasons']}  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)


if __name__ == "__main__":
    main()
