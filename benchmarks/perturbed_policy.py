"""How much ARS noise a good policy survives: a run's policy with its searched parameters
perturbed as one ARS direction would perturb them, on the same courses, for several noise
levels. It says which `ars.noise_std` (and so which step) keeps a competent start competent
(issue: PI-ARS from the DAgger student, docs/DAGGER.md).

    OPENBLAS_NUM_THREADS=1 python benchmarks/perturbed_policy.py RUN_DIR \
        --noise-std 0 0.002 0.005 0.01 0.02 --pairs 2 --episodes 5 --seed 1000 --time-limit-s 40

For each noise level sigma, `--pairs` directions eps ~ N(0, I) over the parameters whose names
start with `--prefix` (PI-ARS searches `head.`), each run as theta + sigma eps and
theta - sigma eps (an antithetic pair, as ARS runs it) on the first `--episodes` courses of
`piars eval`'s seed `--seed` at `--time-limit-s`. The directions come from one generator
seeded by `--draw-seed`, the same for every sigma, so the levels differ only in scale.
One line per level:
    RESULT noise_std=<s> success=<rate> distance_m=<mean> distance_sem_m=<s.e.> episodes=<n>
"""

from __future__ import annotations

import argparse
import math
import sys

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402
import torch  # noqa: E402

from piars.experiment.evaluate import (  # noqa: E402
    episode_seeds,
    evaluation_episode,
    task_env_args,
)
from piars.experiment.run_folder import load_trained_policy, make_policy_env  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir")
    p.add_argument("--noise-std", type=float, nargs="+", default=[0.0, 0.005, 0.01, 0.02])
    p.add_argument("--pairs", type=int, default=2, help="antithetic directions per level")
    p.add_argument("--episodes", type=int, default=5, help="courses per perturbed policy")
    p.add_argument("--seed", type=int, default=1000, help="piars eval's course seed")
    p.add_argument("--time-limit-s", type=float, default=40.0)
    p.add_argument("--prefix", default="head.", help="the searched parameters' name prefix")
    p.add_argument("--draw-seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.pairs < 1 or args.episodes < 1:
        p.error("--pairs and --episodes: at least 1")
    if any(not (math.isfinite(s) and s >= 0) for s in args.noise_std):
        p.error("--noise-std: numbers >= 0")

    trained = load_trained_policy(args.run_dir)
    params = [t for name, t in trained.network.named_parameters()
              if name.startswith(args.prefix)]
    if not params:
        p.error(f"--prefix {args.prefix!r}: no parameter of the network starts with it")
    theta = [t.detach().clone() for t in params]
    size = sum(t.numel() for t in theta)
    generator = torch.Generator().manual_seed(args.draw_seed)
    directions = [[torch.randn(t.shape, generator=generator) for t in theta]
                  for _ in range(args.pairs)]
    env_id, kwargs, max_steps = task_env_args(trained, None, args.time_limit_s)
    env = make_policy_env(env_id, kwargs, max_steps, trained.env_id)
    seeds = episode_seeds(args.seed, args.episodes)
    norm = math.sqrt(sum(float((t ** 2).sum()) for t in theta))
    print(f"{args.run_dir}: {size} parameters under {args.prefix!r}, norm {norm:.2f}; "
          f"{args.pairs} pairs x {args.episodes} courses per level", flush=True)
    try:
        for sigma in args.noise_std:
            signs = (1.0,) if sigma == 0.0 else (1.0, -1.0)
            results = []
            for direction in directions[:1] if sigma == 0.0 else directions:
                for sign in signs:
                    with torch.no_grad():
                        for t, base, eps in zip(params, theta, direction, strict=True):
                            t.copy_(base + sign * sigma * eps)
                    results += [evaluation_episode(trained, env, s) for s in seeds]
            with torch.no_grad():
                for t, base in zip(params, theta, strict=True):
                    t.copy_(base)
            distances = np.array([r.distance_m for r in results])
            sem = distances.std(ddof=1) / math.sqrt(distances.size) if distances.size > 1 else 0
            print(f"RESULT noise_std={sigma:g} success={np.mean([r.success for r in results]):.3f} "
                  f"distance_m={distances.mean():.3f} distance_sem_m={sem:.3f} "
                  f"episodes={len(results)}", flush=True)
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
