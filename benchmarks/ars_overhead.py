"""ARS engine overhead on HalfCheetah-v5 at 32 directions (V2-t, horizon 1000).

Prints two figures:
- the learner's share of an iteration spent outside rollouts (directions, broadcast, ranking,
  update, normaliser merge), median over the timed iterations, Ray with `--workers` workers;
- the rollout throughput (env steps per second inside `Backend.run`) of Ray with 2 workers over
  Ray with 1 worker, on the same iterations.

    OPENBLAS_NUM_THREADS=1 python benchmarks/ars_overhead.py [--iterations 4] [--backend ray]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from piars.algos.ars_trainer import ARSTrainer
from piars.config import load_config
from piars.runtime.backends import make_backend


def measure(backend: str, workers: int, iterations: int) -> dict[str, float]:
    cfg = load_config("halfcheetah_v2t", overrides=[
        "eval.episodes=0", "train.progress=false", "seed=237"])
    with ARSTrainer(cfg) as trainer:
        t0 = time.perf_counter()
        trainer.backend = make_backend(backend, trainer.worker_spec(), workers)
        start_s = time.perf_counter() - t0
        trainer.step()  # warm-up: workers load MuJoCo, Ray ships the first broadcast
        rows = [trainer.step() for _ in range(iterations)]
        trainer.backend.close()
    rollout_s = sum(r["rollout_s"] for r in rows)
    total_steps = sum(r["steps_per_s"] * r["rollout_s"] for r in rows)
    return {
        "start_s": start_s,
        "learner_share": statistics.median(r["learner_s"] / r["iteration_s"] for r in rows),
        "learner_ms": 1000 * statistics.median(r["learner_s"] for r in rows),
        "iteration_s": statistics.median(r["iteration_s"] for r in rows),
        "rollout_steps_per_s": total_steps / rollout_s,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=4, help="timed iterations per setting")
    p.add_argument("--backend", default="ray", choices=("serial", "pool", "ray"))
    args = p.parse_args(argv)

    one = measure(args.backend, 1, args.iterations)
    print(f"{args.backend} workers=1: {one['rollout_steps_per_s']:.0f} steps/s in rollouts, "
          f"iteration {one['iteration_s']:.2f} s, learner {one['learner_ms']:.1f} ms "
          f"({100 * one['learner_share']:.3g}%), start {one['start_s']:.1f} s", flush=True)
    two = measure(args.backend, 2, args.iterations)
    print(f"{args.backend} workers=2: {two['rollout_steps_per_s']:.0f} steps/s in rollouts, "
          f"iteration {two['iteration_s']:.2f} s, learner {two['learner_ms']:.1f} ms "
          f"({100 * two['learner_share']:.3g}%), start {two['start_s']:.1f} s", flush=True)
    speedup = two["rollout_steps_per_s"] / one["rollout_steps_per_s"]
    print(f"RESULT learner_share_outside_rollouts={100 * two['learner_share']:.3g}% (goal <= 5%) "
          f"{args.backend}_2_workers_over_1={speedup:.2f}x (goal >= 1.8x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
