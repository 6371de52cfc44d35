"""The binned foothold head against plain squared error, on the same data: students trained
offline on a finished DAgger run's aggregated dataset, then evaluated on the same courses.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dagger_ablation.py RUN_DIR --out OUT_DIR \
        --arm binned policy.kwargs.action_bins=31 --arm mse policy.kwargs.action_bins=0 \
        --steps 6000 --episodes 50 --eval-seed 2000 --time-limit-s 40

Each arm is RUN_DIR's config with the arm's overrides (policy.kwargs.*, dagger.* such as
dagger.liftoff_weight=1), a fresh network from the run's seed, the run's dataset and its
observation normaliser as they stood at its newest checkpoint, and ``--steps`` Adam steps
(`piars.algos.dagger.DAgger.train_round`, ``dagger.gradient_steps`` a round, the run's
batch size and learning rate). No rollouts: the data are exactly the run's for every arm.
Each arm becomes a run folder OUT_DIR/<name> (config.yaml, one checkpoint) that ``piars eval``
reads, and is evaluated there on ``--episodes`` courses of ``--eval-seed`` (the campaign's
final courses: 50 of seed 2000 at 40 s) by `piars.experiment.evaluate.evaluate_run`, which
writes OUT_DIR/<name>/eval.json. One line per arm:
    RESULT arm=<name> success=<rate> distance_m=<mean> train_cpu_s=<s> eval_wall_s=<s>
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from piars.runtime.threads import limit_threads

limit_threads()

from piars.algos.dagger import DAgger  # noqa: E402
from piars.config import apply_overrides, dump_config, parse_config, read_yaml, to_dict  # noqa: E402
from piars.experiment.checkpoint import (  # noqa: E402
    atomic_write_text,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from piars.experiment.evaluate import evaluate_run  # noqa: E402
from piars.runtime.policies import policy_state  # noqa: E402


def train_arm(run_dir: Path, out: Path, name: str, overrides: list[str], steps: int,
              chunk: int) -> float:
    """Train one arm into ``out/name``; returns its training CPU seconds."""
    source = read_yaml(run_dir / "config.yaml")
    if source.get("algo") != "dagger":
        raise SystemExit(f"{run_dir}: not a dagger run (algo={source.get('algo')})")
    data = apply_overrides(to_dict(parse_config(source)), overrides)
    data["description"] = (f"offline student on the dataset of {run_dir} "
                           f"({' '.join(overrides) or 'its own settings'}, {steps} steps)")
    data["dagger"]["gradient_steps"] = chunk
    cfg = parse_config(data)
    payload = load_checkpoint(latest_checkpoint(run_dir), "dagger", side=True)
    state = payload["state"]["algorithm"]
    algo = DAgger(cfg)
    try:
        algo.normalizer.load_state_dict(state["normalizer"])
        algo.dataset.load_state_dict(state["replay"])
        start = time.process_time()
        rounds = math.ceil(steps / chunk)
        for round_ in range(1, rounds + 1):
            algo.dagger_config.gradient_steps = min(chunk, steps - (round_ - 1) * chunk)
            losses = algo.train_round(round_)
            print(f"  {name}: round {round_}/{rounds} loss {losses['dagger/loss']:.3f} "
                  f"lift-off x error {1000 * losses['dagger/liftoff_x_error_m']:.1f} mm",
                  flush=True)
        cpu_s = time.process_time() - start
        arm_dir = out / name
        arm_dir.mkdir(parents=True, exist_ok=True)
        cfg.dagger.gradient_steps = chunk
        atomic_write_text(arm_dir / "config.yaml", dump_config(cfg))
        save_checkpoint(arm_dir / "checkpoints", rounds, {
            "counters": {"iteration": rounds, "episodes": 0, "env_steps": 0, "wall_s": cpu_s,
                         "last_eval_return": math.nan, "reached_target_at": None},
            "algorithm": {"policy": policy_state(algo.policy),
                          "normalizer": algo.normalizer.state_dict()}}, "dagger")
    finally:
        algo.close()
    return cpu_s


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--arm", nargs="+", action="append", required=True,
                   metavar=("NAME", "KEY=VALUE"), help="an arm: its name and overrides")
    p.add_argument("--steps", type=int, default=6000)
    p.add_argument("--chunk", type=int, default=1500, help="steps per shuffled round")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--eval-seed", type=int, default=2000)
    p.add_argument("--time-limit-s", type=float, default=40.0)
    args = p.parse_args(argv)
    for name, *overrides in args.arm:
        cpu_s = train_arm(args.run_dir, args.out, name, overrides, args.steps, args.chunk)
        t0 = time.perf_counter()
        summary = evaluate_run(args.out / name, episodes=args.episodes, seed=args.eval_seed,
                               time_limit_s=args.time_limit_s)
        print(f"RESULT arm={name} success={summary.success_rate:.3f} "
              f"distance_m={summary.distance_mean_m:.3f} train_cpu_s={cpu_s:.0f} "
              f"eval_wall_s={time.perf_counter() - t0:.0f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
