"""A digest of fixed rollouts, to check that a speed change leaves the behaviour unchanged.

    OPENBLAS_NUM_THREADS=1 python benchmarks/trajectory_digest.py
    PYTHONPATH=OTHER_CHECKOUT/src OPENBLAS_NUM_THREADS=1 python benchmarks/trajectory_digest.py

Steps each task from fixed seeds with a seeded stream of random actions (both cameras on) and
hashes every observation, reward and base position, so two checkouts print the same line when,
and only when, their environments agree to the last bit on these rollouts:
    RESULT digest=<sha256> steps=<n> engine=<name>
Run it on both sides of a change that should only make things faster (a compiled function, a
tighter loop); a change that rounds differently anywhere in the physics, the controller or the
cameras shows up as a different digest.
"""

from __future__ import annotations

import argparse
import hashlib

from piars.runtime.threads import limit_threads

limit_threads()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import piars.envs  # noqa: E402, F401  (registers the tasks)
from piars.envs.physics import ENGINES  # noqa: E402

TASKS = ["piars/UnevenSteppingStones-v0", "piars/QuincuncialPiles-v0",
         "piars/MovingPlatforms-v0", "piars/IndoorNavigation-v0"]


def digest(tasks: list[str], engine: str, episodes: int, steps: int) -> tuple[str, int]:
    h = hashlib.sha256()
    total = 0
    for task in tasks:
        env = gym.make(task, engine=engine)
        rng = np.random.default_rng(5)
        for episode in range(episodes):
            env.reset(seed=episode)
            for _ in range(steps):
                action = rng.uniform(-0.6, 0.6, env.action_space.shape).astype(np.float32)
                obs, reward, terminated, truncated, info = env.step(action)
                for key in sorted(obs):
                    h.update(np.ascontiguousarray(obs[key]).tobytes())
                h.update(np.float64(reward).tobytes())
                h.update(np.asarray(info["base_position"], dtype=np.float64).tobytes())
                total += 1
                if terminated or truncated:
                    break
        env.close()
    return h.hexdigest(), total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=TASKS)
    parser.add_argument("--engine", default="mujoco", choices=ENGINES)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--steps", type=int, default=120, help="policy steps per episode at most")
    args = parser.parse_args()
    value, total = digest(args.tasks, args.engine, args.episodes, args.steps)
    print(f"RESULT digest={value} steps={total} engine={args.engine}")


if __name__ == "__main__":
    main()
