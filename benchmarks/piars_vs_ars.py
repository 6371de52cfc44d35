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
Indoor navigation uses the paper's k = 30 for PI (`piars.config` resolves k per task).
`--step-size` and `--noise-std` override the presets' (both algorithms alike); `--algos` runs a
subset.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import shutil
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from piars.cli import RESUMABLE_PREFIXES
from piars.config import load_config, read_yaml, to_dict
from piars.experiment.checkpoint import list_checkpoints
from piars.experiment.logger import read_metrics

PRESETS = {"piars": "piars_quick", "ars_e2e": "ars_e2e_quick"}


def _flat(data: dict, prefix: str = "") -> dict[str, object]:
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _differences(found: dict, expected: dict) -> list[str]:
    """Settings where a run folder's config differs from this comparison's, as `key=found
    (asked)`; the fields `piars train --resume` may change (budgets, backend) are left out, and
    so is the description, a sentence that also names the budget and backend overrides."""
    found, expected = _flat(found), _flat(expected)
    return [f"{key}={found[key]!r} (asked {value!r})" for key, value in expected.items()
            if key in found and found[key] != value and key != "description"
            and not key.startswith(RESUMABLE_PREFIXES)]


def run_one(root: Path, task: str, algo: str, seed: int, args: argparse.Namespace) -> Path:
    """Train one (task, algorithm, seed) into its run folder under `root`, reusing what is there.

    A finished run with this budget is kept; a finished run with a smaller budget, or an
    interrupted one with a checkpoint, is resumed to this budget (resuming is exact, so the
    result equals a run made in one go); anything else starts again from scratch.
    """
    run_dir = root / f"{task}-{PRESETS[algo]}-s{seed}"
    overrides = [f"seed={seed}", f"env.id=piars/{task}-v0",
                 f"ars.num_directions={args.directions}", f"ars.top_directions={args.top}",
                 f"eval.every={args.eval_every}", f"eval.episodes={args.eval_episodes}",
                 "eval.fixed_episodes=true", "eval.at_start=true"]
    if args.eval_seed is not None:
        overrides.append(f"eval.seed={args.eval_seed}")
    overrides += list(getattr(args, "extra_overrides", None) or [])
    if args.step_size is not None:
        overrides.append(f"ars.step_size={args.step_size}")
    if args.noise_std is not None:
        overrides.append(f"ars.noise_std={args.noise_std}")
    budget = f"train.max_episodes={args.episodes}"
    done = run_dir / "done"
    resumable = (run_dir / "config.yaml").is_file() and bool(
        list_checkpoints(run_dir / "checkpoints"))
    if resumable:
        config = read_yaml(run_dir / "config.yaml")
        expected = to_dict(load_config(PRESETS[algo], overrides=overrides))
        if differences := _differences(config, expected):
            raise SystemExit(f"{run_dir}: made with other settings than this comparison's: "
                             f"{'; '.join(differences)}; use another --root")
        if done.is_file() and config["train"]["max_episodes"] >= args.episodes:
            return run_dir
        command = ["--resume", str(run_dir), budget]
    else:
        if run_dir.exists():  # an attempt without a checkpoint: start it again from scratch
            shutil.rmtree(run_dir)
        command = ["--preset", PRESETS[algo], *overrides, budget, "--run-dir", str(run_dir)]
    done.unlink(missing_ok=True)
    command = [sys.executable, "-m", "piars.cli", "train", *command, "--backend", "serial",
               "--no-progress"]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    with open(root / f"{run_dir.name}.log", "a") as log:
        result = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, env=env)
    if result.returncode != 0:
        raise RuntimeError(f"{run_dir.name} failed with exit code {result.returncode}; "
                           f"see {root / (run_dir.name + '.log')}")
    done.touch()
    return run_dir


def _standard_error(values: list[float]) -> float:
    return statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else math.nan


def run_statistics(run_dir: Path, episodes: int) -> dict[str, float]:
    """One run's evaluations up to `episodes`: the first, the final, and two changes against the
    first (each seed starts from its own initial policy on its own courses, and those starts
    differ more than the algorithms do): the mean of the last three evaluations, which one
    evaluation's luck moves less, and the mean of the evaluations after half the budget."""
    rows = [r for r in read_metrics(run_dir / "metrics.csv")
            if r["episodes"] <= episodes and math.isfinite(r["eval_return_mean"])]
    evals = [(r["episodes"], r["eval_return_mean"]) for r in rows]
    first, final = evals[0][1], evals[-1][1]
    second_half = [value for at, value in evals if at > episodes / 2]
    # NaN in runs made before the success rate was logged
    successes = [r.get("eval_success_rate", math.nan) for r in rows]
    return {"first": first, "final": final, "final_change": final - first,
            "late_change": statistics.mean(value for _, value in evals[-3:]) - first,
            "second_half_change": statistics.mean(second_half) - first,
            "first_success": successes[0], "final_success": successes[-1]}


def _mean_se(values: list[float], signed: bool = False) -> str:
    sign = "+" if signed else ""
    return f"{statistics.mean(values):{sign}.3f} +- {_standard_error(values):.3f}"


def _rate_se(values: list[float]) -> str:
    """A success rate's mean +- s.e. over runs, in percent; "n/a" where a run logged none."""
    if any(not math.isfinite(v) for v in values):
        return "n/a"
    return f"{100 * statistics.mean(values):.0f} % +- {100 * _standard_error(values):.0f}"


def summary_rows(stats: dict[str, dict[int, dict[str, float]]], episodes: int) -> list[str]:
    """Markdown rows from {algo: {seed: run_statistics}}: algo, runs, first and final evaluation
    (mean +- s.e.), the first and final success rates, the changes against each run's first
    evaluation, per-run finals."""
    rows = []
    for algo, by_seed in stats.items():
        runs = list(by_seed.values())
        column = {key: [run[key] for run in runs] for key in runs[0]}
        rows.append(f"| {algo} | {len(runs)} | {episodes} | {statistics.mean(column['first']):.3f} "
                    f"| {_mean_se(column['final'])} | {_rate_se(column['first_success'])} | "
                    f"{_rate_se(column['final_success'])} | "
                    f"{_mean_se(column['final_change'], True)} | "
                    f"{_mean_se(column['late_change'], True)} | "
                    f"{_mean_se(column['second_half_change'], True)} | "
                    f"{', '.join(f'{v:.2f}' for v in column['final'])} |")
    return rows


def paired_line(stats: dict[str, dict[int, dict[str, float]]]) -> str | None:
    """PI-ARS minus end-to-end ARS seed by seed (same seed: same initial network, same courses),
    mean +- s.e. of the differences; None unless both ran on two seeds or more."""
    if not {"piars", "ars_e2e"} <= stats.keys():
        return None
    seeds = sorted(set(stats["piars"]) & set(stats["ars_e2e"]))
    if len(seeds) < 2:
        return None
    parts = []
    for key in ("final", "late_change", "second_half_change"):
        diffs = [stats["piars"][s][key] - stats["ars_e2e"][s][key] for s in seeds]
        parts.append(f"{key}={_mean_se(diffs, True)}")
    return f"PAIRED piars-ars_e2e seeds={len(seeds)} " + " ".join(parts)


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

    # seed-major order, so a comparison stopped early still has every (task, algo) pair
    jobs = [(task, algo, seed) for seed, task, algo
            in itertools.product(args.seeds, args.tasks, args.algos)]
    with ThreadPoolExecutor(max_workers=args.lanes) as pool:
        done = list(pool.map(lambda job: run_one(args.root, *job, args), jobs))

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
