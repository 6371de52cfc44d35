"""Learning check on the synthetic moving-bar task (`piars.experiment.moving_bar`), in seconds.

Two 8x10 depth images show a bar moving one pixel per step; the reward is highest when the
first action tracks the bar's column, so the policy must read the images. 12-step episodes,
return in [0, 12]; the best constant action scores about 5.4. Prints the mean return of 50
fixed evaluation episodes every 10 iterations for: ARS on the head over a frozen encoder
(PI off), PI-ARS, and end-to-end ARS, for each initialisation (policy.init).
Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/piars_moving_bar.py [--iterations 60]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from piars.experiment.moving_bar import MovingBarEnv, moving_bar_config
from piars.experiment.runner import Runner


def evaluate(algorithm, episodes: int = 50) -> float:
    env = MovingBarEnv()
    search = algorithm.search
    snapshot = search.normalizer.snapshot()
    search.flat.set(search.theta)
    total = 0.0
    for k in range(episodes):
        obs, _ = env.reset(seed=10_000 + k)
        for _ in range(12):
            normalised = {key: np.asarray(v, np.float32) for key, v in snapshot(obs).items()}
            obs, reward, *_ = env.step(search.policy.act(normalised))
            total += reward
    return total / episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--directions", type=int, default=16)
    args = parser.parse_args()
    runs = (("head only, PI off", "piars", 0), ("PI-ARS", "piars", 2),
            ("end-to-end ARS", "ars_e2e", 0))
    for init in ("torch", "scaled"):
        for label, algo, pi_steps in runs:
            cfg = moving_bar_config(algo=algo, iterations=args.iterations, horizon=12,
                                    steps_per_iteration=pi_steps)
            cfg.policy.kwargs = dict(cfg.policy.kwargs, init=init)
            cfg.ars.num_directions = args.directions
            cfg.ars.top_directions = args.directions // 2
            t0 = time.perf_counter()
            curve = []
            with Runner(cfg) as runner:
                for i in range(args.iterations):
                    runner.iterate()
                    if i % 10 == 0 or i == args.iterations - 1:
                        curve.append(f"{evaluate(runner.algorithm):.2f}")
            print(f"init={init:6s} {label:18s} {' '.join(curve)}  "
                  f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
