"""Robustness check of the task environments: no action, however wild, breaks an episode.

    OPENBLAS_NUM_THREADS=1 python benchmarks/env_robustness.py --episodes 200

For every task and for two policies (uniform random actions in [-1, 1]; random extreme
actions, every entry -1 or +1), runs N episodes with both cameras on and counts exceptions,
non-finite observations or rewards, episodes that end without a termination reason, and the
termination reasons. Exits 1 if any check fails.
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import time
import traceback

from piars.runtime.threads import limit_threads

limit_threads()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from piars.envs import task_versions  # noqa: E402  (and registers the environments)

# The newest version of every task, and the privileged height-scan references.
TASK_IDS = [task_versions(task)[-1] for task in (
    "UnevenSteppingStones", "EasySteppingStones", "FourStoneCourse", "QuincuncialPiles",
    "MovingPlatforms", "IndoorNavigation")] + sorted(k for k in gym.registry if "HeightScan" in k)


def check(env_id: str, policy_name: str, episodes: int, seed: int,
          engine: str = "mujoco") -> tuple[dict, int]:
    # the id's own wrappers (a height scan's observation, the time limit the env also keeps)
    env = gym.make(env_id, engine=engine, disable_env_checker=True, max_episode_steps=-1)
    rng = np.random.default_rng(seed)
    if policy_name == "random":
        def policy():
            return rng.uniform(-1.0, 1.0, 20)
    else:
        def policy():
            return rng.choice([-1.0, 1.0], 20)
    reasons: collections.Counter = collections.Counter()
    failures = 0
    for episode in range(episodes):
        try:
            obs, _ = env.reset(seed=seed + episode)
            while True:
                obs, reward, terminated, truncated, info = env.step(policy())
                values = obs.values() if isinstance(obs, dict) else (obs,)
                if not all(np.isfinite(v).all() for v in values) or not math.isfinite(reward):
                    failures += 1
                    reasons["NON-FINITE OBSERVATION OR REWARD"] += 1
                    break
                if terminated or truncated:
                    reason = info.get("termination_reason")
                    if reason is None:
                        failures += 1
                    reasons[reason or "NO REASON"] += 1
                    break
        except Exception:  # the point is to count them
            failures += 1
            reasons["EXCEPTION"] += 1
            traceback.print_exc()
    env.close()
    return dict(reasons), failures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tasks", nargs="*", default=TASK_IDS, choices=TASK_IDS)
    parser.add_argument("--engine", default="mujoco", choices=("mujoco", "pybullet"))
    args = parser.parse_args()
    total_failures = 0
    for env_id in args.tasks:
        for policy_name in ("random", "extreme"):
            t0 = time.perf_counter()
            reasons, failures = check(env_id, policy_name, args.episodes, args.seed,
                                      args.engine)
            total_failures += failures
            print(f"{env_id:32s} {args.engine:8s} {policy_name:8s} episodes "
                  f"{args.episodes:4d}  failures {failures}  reasons {reasons}  "
                  f"({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    sys.exit(1 if total_failures else 0)


if __name__ == "__main__":
    main()
