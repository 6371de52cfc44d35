"""Where a PI-ARS iteration's time goes: rollouts against the PI half (replay + 2 PI steps).

Defaults: uneven stepping stones, 4 directions (8 rollouts), 100-step episodes (5 s at 20 Hz),
serial backend, the paper's PI settings (batch 512, k = 5, 2 steps).
Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/dev/piars_iteration.py [--iterations 2]
"""

from __future__ import annotations

import argparse

from piars.algos.pi import PIConfig
from piars.config import (
    ARSConfig,
    BackendConfig,
    Config,
    EnvConfig,
    EvalConfig,
    PolicyConfig,
    TrainConfig,
)
from piars.experiment.runner import Runner
from piars.runtime.replay import ReplayConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--env", default="piars/UnevenSteppingStones-v0")
    parser.add_argument("--directions", type=int, default=4)
    parser.add_argument("--horizon", type=int, default=100)
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--backend", default="serial")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    cfg = Config(
        algo="piars", seed=0,
        env=EnvConfig(id=args.env, max_episode_steps=args.horizon),
        policy=PolicyConfig(name="visual"),
        ars=ARSConfig(variant="V2-t", num_directions=args.directions,
                      top_directions=max(1, args.directions // 2), noise_table_size=1_000_000,
                      record_fraction=1.0),
        eval=EvalConfig(every=1000, episodes=0),
        backend=BackendConfig(name=args.backend, workers=args.workers),
        train=TrainConfig(max_iterations=args.iterations, progress=False),
        extra={"pi": PIConfig(), "replay": ReplayConfig()},
    )
    with Runner(cfg) as runner:
        for _ in range(args.iterations):
            row = runner.iterate()
            share = row["pi_s"] / row["iteration_s"]
            print(f"iteration {runner.iteration}: {row['iteration_s']:.1f} s, rollouts "
                  f"{row['rollout_s']:.1f} s ({row['env_steps']:.0f} env steps so far), "
                  f"replay + PI {row['pi_s']:.2f} s = {100 * share:.1f} %, "
                  f"infonce {row.get('pi/infonce', float('nan')):.3f}")


if __name__ == "__main__":
    main()
