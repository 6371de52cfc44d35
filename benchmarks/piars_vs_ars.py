"""PI-ARS against end-to-end ARS at one machine's scale (docs/RESULTS.md section 2).

Runs `piars train` for every (task, algorithm, seed) with the quick presets and the same
episode budget, in `--lanes` parallel processes (serial backend each, one core per lane), one
run folder per run under `--root`. A run folder that already holds a finished run (a `done`
marker) of this budget is kept; an interrupted run, or a finished one with a smaller budget, is
resumed from its last checkpoint (exactly: the result is the run made in one go), so a
comparison continues where it stopped and `--episodes` can grow afterwards. Then, per task,
`piars plot` draws the mean and standard error of the evaluation return of each algorithm and
a table of first and final evaluations is printed, with the success rate (course crossed, goal
reached) of the final evaluation beside the returns.

    OPENBLAS_NUM_THREADS=1 python benchmarks/piars_vs_ars.py \
        --tasks UnevenSteppingStones IndoorNavigation --seeds 0 1 2 --episodes 256 \
        --root runs/piars_vs_ars --figures docs/figures

Every evaluation uses the same `--eval-episodes` courses (`eval.fixed_episodes=true`), so a
curve shows the policy changing, not the terrain being redrawn, and the initial policy is
evaluated before the first iteration (`eval.at_start=true`), so a curve starts at episode 0.
Indoor navigation uses the paper's k = 30 for PI (`piars.algos.pi.default_pi_k`, which the
config loader applies per task).
`--step-size` and `--noise-std` override the presets' (both algorithms alike); `--algos` runs a
subset. The run folders and the table come from `piars.experiment.campaign`.
"""

from __future__ import annotations

import argparse
import itertools
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from piars.experiment.campaign import (
    PRESETS,
    RunSettings,
    paired_line,
    run_one,
    run_statistics,
    summary_rows,
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["UnevenSteppingStones", "IndoorNavigation"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--episodes", type=int, default=256, help="training episodes per run")
    p.add_argument("--directions", type=int, default=4)
    p.add_argument("--top", type=int, default=2)
    p.add_argument("--eval-every", type=int, default=4)
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--set", dest="extra_overrides", action="append", metavar="KEY=VALUE",
                   help="a further config override for every run (repeatable)")
    p.add_argument("--eval-seed", type=int, default=None,
                   help="one set of evaluation courses for every run (default: each run's seed)")
    p.add_argument("--algos", nargs="+", choices=sorted(PRESETS), default=list(PRESETS))
    p.add_argument("--step-size", type=float, default=None, help="default: the presets' 0.02")
    p.add_argument("--noise-std", type=float, default=None, help="default: the presets' 0.02")
    p.add_argument("--lanes", type=int, default=os.cpu_count() or 1)
    p.add_argument("--root", type=Path, default=Path("runs/piars_vs_ars"))
    p.add_argument("--figures", type=Path, default=None, help="default: --root")
    args = p.parse_args(argv)
    args.root.mkdir(parents=True, exist_ok=True)
    figures = args.figures or args.root
    figures.mkdir(parents=True, exist_ok=True)

    settings = RunSettings(
        directions=args.directions, top=args.top, episodes=args.episodes,
        eval_every=args.eval_every, eval_episodes=args.eval_episodes, eval_seed=args.eval_seed,
        step_size=args.step_size, noise_std=args.noise_std,
        extra_overrides=tuple(args.extra_overrides or ()))
    # seed-major order, so a comparison stopped early still has every (task, algo) pair
    jobs = [(task, algo, seed) for seed, task, algo
            in itertools.product(args.seeds, args.tasks, args.algos)]
    with ThreadPoolExecutor(max_workers=args.lanes) as pool:
        done = list(pool.map(lambda job: run_one(args.root, *job, settings), jobs))

    for task in args.tasks:
        task_jobs = [(d, algo, seed) for d, (t, algo, seed) in zip(done, jobs, strict=True)
                     if t == task]
        out = figures / f"{task}_piars_vs_ars.png"
        subprocess.run([sys.executable, "-m", "piars.cli", "plot",
                        *(str(d) for d, _, _ in task_jobs), "--out", str(out), "--title",
                        f"{task}: {args.directions} directions, {len(args.seeds)} seeds"],
                       check=True)
        stats: dict[str, dict[int, dict[str, float]]] = {}
        for run_dir, algo, seed in task_jobs:
            stats.setdefault(algo, {})[seed] = run_statistics(run_dir, args.episodes)
        print(f"\n{task}\n| algo | runs | episodes | first eval (mean) | final eval (mean +- s.e.) "
              f"| first eval success rate | final eval success rate "
              f"| final - first per run (mean +- s.e.) | last 3 evals - first per run "
              f"| second-half evals - first per run | per-run final evals |\n"
              f"|---|---|---|---|---|---|---|---|---|---|---|")
        print("\n".join(summary_rows(stats, args.episodes)))
        if (line := paired_line(stats)) is not None:
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
