"""A digest of fixed rollouts: the behaviour of the environments, to the last bit, as one line.

Steps each task from fixed seeds with a seeded stream of random actions (both cameras on) and
hashes every observation, reward and base position, so two checkouts give the same digest when,
and only when, their environments agree to the last bit on these rollouts. A change that only
makes things faster (a compiled function, a tighter loop) must leave it unchanged; a change that
rounds differently anywhere in the physics, the controller or the cameras changes it.

    OPENBLAS_NUM_THREADS=1 python -m piars.envs.digest --engine mujoco
    RESULT digest=<sha256> steps=<n> engine=<name>

The digest also depends on the BLAS kernels: OpenBLAS picks them by CPU, and those with fused
multiply-add (Haswell and later, Zen) round differently from the older ones (Sandybridge,
Prescott). ``OPENBLAS_CORETYPE=Haswell`` fixes the choice on any x86-64 CPU with AVX2;
`tests/test_trajectory_digest.py` runs it so, and docs/CONTRIBUTING.md states the rule.
"""

from __future__ import annotations

import argparse
import hashlib

import gymnasium as gym
import numpy as np
from threadpoolctl import threadpool_limits

import piars.envs  # noqa: F401  (registers the tasks)
from piars.envs.physics import ENGINES

# The -v0 ids keep their behaviour: the digests recorded in docs/ and in the tests are on them.
DIGEST_TASKS = ("piars/UnevenSteppingStones-v0", "piars/QuincuncialPiles-v0",
                "piars/MovingPlatforms-v0", "piars/IndoorNavigation-v0")


def trajectory_digest(tasks: tuple[str, ...] | list[str], engine: str, episodes: int,
                      steps: int, film: bool = False) -> tuple[str, int]:
    """(sha256 hex digest, policy steps taken) of `episodes` episodes of at most `steps` steps
    per task, reset seeds 0, 1, ..., actions uniform in [-0.6, 0.6] from generator seed 5.
    ``film`` renders a video frame before every step (the frames are not hashed): the digest
    must be the unfilmed one, as drawing changes nothing that is simulated."""
    h = hashlib.sha256()
    total = 0
    for task in tasks:
        env = gym.make(task, engine=engine, render_mode="rgb_array" if film else None)
        rng = np.random.default_rng(5)
        for episode in range(episodes):
            env.reset(seed=episode)
            for _ in range(steps):
                action = rng.uniform(-0.6, 0.6, env.action_space.shape).astype(np.float32)
                if film:
                    env.render()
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


def main(argv: list[str] | None = None) -> None:
    threadpool_limits(1)  # one BLAS thread, as in every rollout process
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(DIGEST_TASKS))
    parser.add_argument("--engine", default="mujoco", choices=ENGINES)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--steps", type=int, default=120, help="policy steps per episode at most")
    parser.add_argument("--film", action="store_true", help="render a frame before each step")
    args = parser.parse_args(argv)
    value, total = trajectory_digest(args.tasks, args.engine, args.episodes, args.steps,
                                     args.film)
    print(f"RESULT digest={value} steps={total} engine={args.engine}"
          + (" filmed" if args.film else ""))


if __name__ == "__main__":
    main()
