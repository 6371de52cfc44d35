"""PI-ARS against end-to-end ARS over seeds: the run folders and the reports on them.

What `benchmarks/piars_vs_ars.py` and `benchmarks/campaign.py` (docs/RESULTS.md) share, and
what their reports compute, so that the tests check the same code the scripts run:

- `run_one` trains one (task, algorithm, seed) with the quick presets into its run folder, or
  keeps or resumes the one there (`config_differences` refuses a folder made with other
  settings);
- `run_statistics`, `summary_rows` and `paired_line`: the comparison's table of evaluation
  returns and success rates, and PI-ARS minus ARS seed by seed;
- `status_lines`, `curve_summary` / `curves_report` and `markdown_report`: where a campaign's
  runs stand, what their evaluation curves do, and the campaign file as Markdown tables;
- `best_run`: the run `benchmarks/ship_policy.py` ships.

Means and standard errors come from `piars.experiment.stats.mean_stderr`.
"""

from __future__ import annotations

import math
import os
import shutil
import statistics
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from piars.config import load_config, read_yaml, to_dict
from piars.envs import task_versions
from piars.errors import ConfigError
from piars.experiment.checkpoint import list_checkpoints
from piars.experiment.logger import read_metrics
from piars.experiment.runner import RESUMABLE_PREFIXES
from piars.experiment.stats import mean_stderr_scalar

PRESETS = {"piars": "piars_quick", "ars_e2e": "ars_e2e_quick", "ars_scan": "ars_scan_quick"}
# The privileged reference (ARS on a true height scan, piars.envs.height_scan): its runs see
# the task through the task's height-scan id instead of its cameras.
PRIVILEGED_ALGOS = ("ars_scan",)
# What PI-ARS is compared with, seed by seed: the same network without PI, and the
# privileged reference (what perception costs).
BASELINES = ("ars_e2e", "ars_scan")
BASELINE_LABELS = {"ars_e2e": "ARS", "ars_scan": "the height-scan reference (ars_scan)"}


@dataclass(frozen=True)
class RunSettings:
    """What every run of one comparison shares, besides task, algorithm and seed."""

    directions: int
    top: int
    episodes: int  # the training budget
    eval_every: int
    eval_episodes: int
    eval_seed: int | None = None  # None: each run evaluates on its own seed's courses
    step_size: float | None = None  # None: the presets'
    noise_std: float | None = None
    extra_overrides: tuple[str, ...] = ()
    env_version: str | None = None  # "v0", "v1"; None: the task's newest registered version
    # (algorithm, override) pairs: settings only one algorithm reads (pi.* for piars)
    algo_overrides: tuple[tuple[str, str], ...] = ()


def task_env_id(task: str, version: str | None = None) -> str:
    """piars/<task>-<version>; without a version the newest one registered (the camera layout
    is part of the version: -v0 the first campaign's, -v1 the current one)."""
    versions = task_versions(task)
    if not versions:
        raise SystemExit(f"piars/{task}: no such task")
    if version is None:
        return versions[-1]
    env_id = f"piars/{task}-{version}"
    if env_id not in gym.registry:
        raise SystemExit(f"{env_id} is not registered (allowed versions: "
                         f"{', '.join(v.rsplit('-', 1)[1] for v in versions)})")
    return env_id


def algo_env_id(task: str, algo: str, version: str | None = None) -> str:
    """The id `algo`'s runs of `task` train and are judged on: the task's (its `version`, the
    newest without one), or for the privileged reference its height-scan id."""
    if algo in PRIVILEGED_ALGOS:
        env_id = f"piars/{task}HeightScan-v0"
        if env_id not in gym.registry:
            raise SystemExit(f"--algos {algo}: {task} has no height-scan reference id "
                             f"({env_id} is not registered)")
        return env_id
    return task_env_id(task, version)


def _flat(data: Mapping[str, Any], prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def config_differences(found: Mapping[str, Any], expected: Mapping[str, Any]) -> list[str]:
    """Settings where a run folder's config differs from this comparison's, as `key=found
    (asked)`; the fields `piars train --resume` may change (budgets, backend) are left out, and
    so is the description, a sentence that also names the budget and backend overrides."""
    found, expected = _flat(found), _flat(expected)
    return [f"{key}={found[key]!r} (asked {value!r})" for key, value in expected.items()
            if key in found and found[key] != value and key != "description"
            and not key.startswith(RESUMABLE_PREFIXES)]


def run_overrides(task: str, seed: int, settings: RunSettings, algo: str | None = None
                  ) -> list[str]:
    """The config overrides of one run (of `algo`) on top of its algorithm's quick preset."""
    env_id = (algo_env_id(task, algo, settings.env_version) if algo is not None
              else task_env_id(task, settings.env_version))
    overrides = [f"seed={seed}", f"env.id={env_id}",
                 f"ars.num_directions={settings.directions}",
                 f"ars.top_directions={settings.top}",
                 f"eval.every={settings.eval_every}", f"eval.episodes={settings.eval_episodes}",
                 "eval.fixed_episodes=true", "eval.at_start=true"]
    if settings.eval_seed is not None:
        overrides.append(f"eval.seed={settings.eval_seed}")
    overrides += list(settings.extra_overrides)
    overrides += [override for name, override in settings.algo_overrides if name == algo]
    if settings.step_size is not None:
        overrides.append(f"ars.step_size={settings.step_size}")
    if settings.noise_std is not None:
        overrides.append(f"ars.noise_std={settings.noise_std}")
    return overrides


def run_one(root: Path, task: str, algo: str, seed: int, settings: RunSettings) -> Path:
    """Train one (task, algorithm, seed) into its run folder under `root`, reusing what is there.

    A finished run with this budget is kept; a finished run with a smaller budget, or an
    interrupted one with a checkpoint, is resumed to this budget (resuming is exact, so the
    result equals a run made in one go); anything else starts again from scratch. Each run is
    one `piars train` process on the serial backend (one core), logging to ``ROOT/RUN.log``.
    """
    run_dir = root / f"{task}-{PRESETS[algo]}-s{seed}"
    overrides = run_overrides(task, seed, settings, algo)
    budget = f"train.max_episodes={settings.episodes}"
    done = run_dir / "done"
    resumable = (run_dir / "config.yaml").is_file() and bool(
        list_checkpoints(run_dir / "checkpoints"))
    if resumable:
        config = read_yaml(run_dir / "config.yaml")
        expected = to_dict(load_config(PRESETS[algo], overrides=overrides))
        if differences := config_differences(config, expected):
            raise SystemExit(f"{run_dir}: made with other settings than this comparison's: "
                             f"{'; '.join(differences)}; use another --root")
        if done.is_file() and config["train"]["max_episodes"] >= settings.episodes:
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


def _mean_se(values: Sequence[float], signed: bool = False) -> str:
    sign = "+" if signed else ""
    mean, se = mean_stderr_scalar(values)
    return f"{mean:{sign}.3f} +- {se:.3f}"


def _rate_se(values: Sequence[float]) -> str:
    """A success rate's mean +- s.e. over runs, in percent; "n/a" where a run logged none."""
    if any(not math.isfinite(v) for v in values):
        return "n/a"
    mean, se = mean_stderr_scalar(values)
    return f"{100 * mean:.0f} % +- {100 * se:.0f}"


def summary_rows(stats: Mapping[str, Mapping[int, Mapping[str, float]]],
                 episodes: int) -> list[str]:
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


def paired_line(stats: Mapping[str, Mapping[int, Mapping[str, float]]]) -> str | None:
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


def core_hours(run_dir: Path) -> float:
    """Training wall time of one single-process run (one core), from its metrics."""
    return float(read_metrics(run_dir / "metrics.csv")[-1]["wall_s"]) / 3600.0


def status_lines(root: Path, task: str, episodes: int) -> list[str]:
    """Per run folder of `task` under `root`: episodes against the budget `episodes`, training
    hours, the pace and what is left at that pace, the latest and the best evaluation."""
    runs = sorted(root.glob(f"{task}-*-s*/metrics.csv"))
    if not runs:
        return [f"no runs of {task} under {root}"]
    out = []
    for path in runs:
        rows = read_metrics(path)
        last = rows[-1]
        evals = [r for r in rows if math.isfinite(r.get("eval_return_mean", math.nan))]
        done, wall_h = int(last["episodes"]), float(last["wall_s"]) / 3600.0
        left_h = (episodes - done) * wall_h / done if done else math.nan
        line = (f"{path.parent.name}: {done}/{episodes} episodes, {wall_h:.2f} h, "
                f"{done / wall_h if wall_h else math.nan:.0f} episodes/h, "
                f"{max(left_h, 0.0):.2f} h left at this pace")
        if evals:
            e = evals[-1]
            best = max(evals, key=lambda r: r["eval_distance_mean_m"])
            line += (f"; eval at {int(e['episodes'])}: distance {e['eval_distance_mean_m']:.2f} m"
                     f", success {e['eval_success_rate']:.2f}; best distance "
                     f"{best['eval_distance_mean_m']:.2f} m at {int(best['episodes'])}")
        out.append(line)
    return out


def curve_summary(run_dir: Path) -> dict[str, float]:
    """What one run's training-time evaluation curve (mean distance on the fixed courses) does:
    its start, the mean over the second half of the budget and over the last three
    evaluations, and least-squares slopes (m per 1,000 training episodes) over the whole curve
    and over its second half."""
    rows = [r for r in read_metrics(run_dir / "metrics.csv")
            if math.isfinite(r.get("eval_distance_mean_m", math.nan))]
    episodes = np.array([r["episodes"] for r in rows], dtype=float)
    distance = np.array([r["eval_distance_mean_m"] for r in rows], dtype=float)
    late = episodes >= episodes[-1] / 2
    return {"evaluations": len(rows), "start_m": float(distance[0]),
            "second_half_mean_m": float(distance[late].mean()),
            "last3_mean_m": float(distance[-3:].mean()),
            "slope_m_per_1k": float(np.polyfit(episodes / 1000.0, distance, 1)[0]),
            "second_half_slope_m_per_1k": float(
                np.polyfit(episodes[late] / 1000.0, distance[late], 1)[0])}


def curves_report(root: Path, task: str) -> str:
    """Markdown: `curve_summary` of every run of `task` under `root`, and per algorithm the
    mean +- standard error over seeds of the rise above the start and of the slopes."""
    runs = sorted(d for d in root.glob(f"{task}-*-s*") if (d / "metrics.csv").is_file())
    if not runs:
        return f"no runs of {task} under {root}\n"
    out = [f"**{task}**, training-time evaluations (mean distance, m, on the fixed courses)", "",
           "| run | evaluations | start | second-half mean | last 3 | slope per 1k episodes "
           "| second-half slope |", "|---|---|---|---|---|---|---|"]
    by_algo: dict[str, list[dict]] = {}
    by_run: dict[tuple[str, str], dict] = {}
    for run in runs:
        c = curve_summary(run)
        algo, seed = run.name.split("-")[1].removesuffix("_quick"), run.name.rsplit("-s", 1)[1]
        by_algo.setdefault(algo, []).append(c)
        by_run[algo, seed] = c
        out.append(f"| {run.name} | {c['evaluations']} | {c['start_m']:.3f} | "
                   f"{c['second_half_mean_m']:.3f} | {c['last3_mean_m']:.3f} | "
                   f"{c['slope_m_per_1k']:+.3f} | {c['second_half_slope_m_per_1k']:+.3f} |")
    out.append("")
    for algo, curves in by_algo.items():
        parts = []
        for label, values in (
                ("second-half mean - start", [c["second_half_mean_m"] - c["start_m"]
                                              for c in curves]),
                ("last 3 - start", [c["last3_mean_m"] - c["start_m"] for c in curves]),
                ("slope", [c["slope_m_per_1k"] for c in curves]),
                ("second-half slope", [c["second_half_slope_m_per_1k"] for c in curves])):
            mean, se = mean_stderr_scalar(values)
            parts.append(f"{label} {mean:+.3f} +- {se:.3f}")
        out.append(f"- {algo} ({len(curves)} seeds): " + "; ".join(parts))
    seeds = sorted(s for a, s in by_run if a == "piars" and ("ars_e2e", s) in by_run)
    if len(seeds) >= 2:
        key = "second_half_mean_m"
        diffs = [by_run["piars", s][key] - by_run["ars_e2e", s][key] for s in seeds]
        mean, se = mean_stderr_scalar(diffs)
        out.append(f"- PI-ARS minus ARS, second-half mean, seed by seed (seeds "
                   f"{', '.join(seeds)}): " + ", ".join(f"{d:+.3f}" for d in diffs)
                   + f"; {mean:+.3f} +- {se:.3f}")
    return "\n".join(out) + "\n"


def _terminations(counts: Mapping[str, int]) -> str:
    """"reason n, ..." from the most frequent down (ties in the order the evaluation met them)."""
    return ", ".join(f"{reason} {n}" for reason, n in sorted(counts.items(), key=lambda kv: -kv[1]))


def markdown_report(data: Mapping[str, Any]) -> str:
    """The campaign's results (the --json file) as Markdown, per task: every run's final policy
    on the final courses, the oracle's and action 0's figures there, and PI-ARS minus ARS seed
    by seed."""
    out = []
    for task in sorted({r["task"] for r in data.get("runs", [])}):
        runs = sorted((r for r in data["runs"] if r["task"] == task),
                      key=lambda r: (r["algo"] != "piars", r["seed"]))
        first = runs[0]
        settings = data["settings"][task]
        judged = settings.get("final_task", task)  # files before --final-task: the task's own
        where = "" if judged == task else f" of {judged}"
        out += [f"**{task}**: {first['directions']} directions, top {first['top']}, step size "
                f"{first['step_size']}, noise {first['noise_std']}; final policies on "
                f"{settings['final_episodes']} courses{where} never trained on", "",
                "| algo | seed | training episodes | final distance, m | final success rate "
                "| core-hours | final terminations |", "|---|---|---|---|---|---|---|"]
        out += [f"| {r['algo']} | {r['seed']} | {r['episodes']} | {r['final_distance_m']:.3f} "
                f"| {r['final_success_rate']:.2f} | {r['core_hours']:.2f} | "
                f"{_terminations(r.get('final_termination_counts', {}))} |" for r in runs]
        for name, ref in data.get("references", {}).get(task, {}).items():
            final = ref["final"]
            out.append(f"| {name} | | | {final['distance_mean_m']:.3f} | "
                       f"{final['success_rate']:.2f} | | |")
        by = {(r["algo"], r["seed"]): r for r in runs}
        for paired in (p for p in data.get("paired", []) if p["task"] == task):
            baseline = paired.get("baseline", "ars_e2e")  # files before the privileged arm
            per_seed = ", ".join(
                f"{by['piars', s]['final_distance_m'] - by[baseline, s]['final_distance_m']:+.3f}"
                for s in paired["seeds"])
            out += ["", f"PI-ARS minus {BASELINE_LABELS[baseline]} over seeds "
                    f"{paired['seeds']}: distance "
                    f"{paired['distance_diff_mean']:+.3f} +- {paired['distance_diff_se']:.3f} m "
                    f"(s.e.; per seed {per_seed}), success rate "
                    f"{paired['success_diff_mean']:+.3f} +- {paired['success_diff_se']:.3f}."]
        out.append("")
    return "\n".join(out) + ("\n" if out else "")



def paired_differences(runs: Sequence[Mapping[str, Any]], task: str) -> list[dict[str, Any]]:
    """PI-ARS minus each baseline of `BASELINES`, seed by seed, on the final courses: mean and
    standard error of the differences in distance and success rate, for every baseline that
    ran on two or more of PI-ARS's seeds."""
    by = {(r["algo"], r["seed"]): r for r in runs if r["task"] == task}
    out = []
    for baseline in BASELINES:
        seeds = sorted(s for a, s in by if a == "piars" and (baseline, s) in by)
        if len(seeds) < 2:
            continue
        diff_d = [by["piars", s]["final_distance_m"] - by[baseline, s]["final_distance_m"]
                  for s in seeds]
        diff_s = [by["piars", s]["final_success_rate"] - by[baseline, s]["final_success_rate"]
                  for s in seeds]
        (dm, dse), (sm, sse) = mean_stderr_scalar(diff_d), mean_stderr_scalar(diff_s)
        out.append({"task": task, "baseline": baseline, "distance_diff_mean": dm,
                    "distance_diff_se": dse, "success_diff_mean": sm, "success_diff_se": sse,
                    "seeds": seeds})
    return out


def best_run(data: Mapping[str, Any], task: str, algo: str = "piars") -> dict[str, Any]:
    """The run with the highest final success rate, then the longest final distance."""
    runs = [r for r in data.get("runs", []) if r["task"] == task and r["algo"] == algo]
    if not runs:
        raise ConfigError(f"--task {task!r}: no {algo} run in the campaign file (tasks there: "
                          f"{', '.join(sorted({r['task'] for r in data.get('runs', [])}))})")
    return max(runs, key=lambda r: (r["final_success_rate"], r["final_distance_m"]))
