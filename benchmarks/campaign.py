"""The learning campaign of docs/RESULTS.md: PI-ARS against end-to-end ARS, same network.

    OPENBLAS_NUM_THREADS=1 python benchmarks/campaign.py --task UnevenSteppingStones \
        --seeds 0 1 2 --episodes 5000 --directions 4 --top 2 --step-size 0.005 \
        --root runs/campaign --figures docs/figures --json docs/results/campaign.json

Steps, each resumable and each skipped when its output is already there:
1. Training: every (algorithm, seed) with `benchmarks/piars_vs_ars.py`'s `run_one` (the quick
   presets, the serial backend, one process per lane). Every at most 250 training episodes the
   unperturbed policy is evaluated on the same `--eval-episodes` courses of `--eval-seed` for
   every run, at the task's full time limit (`eval.max_episode_steps`), so a curve can show a
   course crossed that the 10-s training episodes cannot reach.
2. Final evaluation: each run's last policy on `--final-episodes` more courses (`piars eval`'s
   seeds of `--final-seed`, another seed stream), written to `RUN/final_eval.json`.
3. References: action 0 and, on the stone courses, the scripted oracle (it plans footholds
   from the true terrain), on both sets of courses, `ROOT/<task>-references.json`.
4. The figure (`piars plot`: distance, success rate and return, each panel with the oracle's
   and action 0's lines on the same courses) and the task's entries of
   the `--json` file: per run, and PI-ARS minus ARS seed by seed.
The script checks that no evaluation course is also a training course.

A run folder holds what a run needs to be resumed or extended; `--episodes` can grow.
Without running anything: `--status` (where each run stands), `--report` (the `--json` file as
Markdown tables), `--curves` (what the training-time evaluation curves do: rise, slopes).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCHMARKS))

from piars.runtime.threads import limit_threads  # noqa: E402

limit_threads()

import numpy as np  # noqa: E402

import piars_vs_ars  # noqa: E402
from piars.config import read_yaml  # noqa: E402
from piars.envs.oracle import SteppingStoneOracle  # noqa: E402
from piars.experiment.evaluate import episode_seeds, evaluate_run  # noqa: E402
from piars.experiment.logger import read_metrics  # noqa: E402
from piars.runtime.episodes import run_episode  # noqa: E402
from piars.runtime.noise import STREAM_ENV, STREAM_EVAL, derive_seed  # noqa: E402
from piars.runtime.rollout import make_env  # noqa: E402

ALGOS = ("piars", "ars_e2e")
MAX_EPISODES_BETWEEN_EVALUATIONS = 250
# The scripted oracle plans footholds on stone courses only (on quincuncial piles it falls
# within 2 s, as action 0 does).
ORACLE_COURSES = ("UnevenSteppingStones", "EasySteppingStones", "FourStoneCourse")


def evaluation_seeds(eval_seed: int, episodes: int) -> list[int]:
    """The training-time evaluation courses (`Runner.evaluation_seeds` with fixed episodes)."""
    return [derive_seed(eval_seed, STREAM_EVAL, k) for k in range(episodes)]


def check_disjoint(args: argparse.Namespace, training_episodes: int) -> None:
    """No evaluation course is a training course of any run (the seeds are 32-bit hashes, so a
    clash is unlikely, and this makes sure)."""
    per_iteration = 2 * args.directions
    iterations = math.ceil(training_episodes / per_iteration)
    evaluation = set(evaluation_seeds(args.eval_seed, args.eval_episodes))
    evaluation |= set(episode_seeds(args.final_seed, args.final_episodes))
    for seed in args.seeds:
        training = {derive_seed(seed, STREAM_ENV, it, i)
                    for it in range(1, iterations + 1) for i in range(args.directions)}
        if clash := training & evaluation:
            raise SystemExit(f"run seed {seed}: evaluation courses {sorted(clash)} are also "
                             "training courses; pick another --eval-seed or --final-seed")


def horizon_steps(task: str) -> int:
    """The task's full time limit in policy steps (its registered max_episode_steps)."""
    env = make_env(f"piars/{task}-v0", {"cameras": False}, None)
    try:
        return int(env.spec.max_episode_steps)
    finally:
        env.close()


def run_policy(task: str, policy: str, seeds: list[int], engine: str) -> dict:
    """The scripted oracle or action 0 on `seeds` at the full time limit, cameras off."""
    env = make_env(f"piars/{task}-v0", {"engine": engine, "cameras": False}, None)
    oracle = SteppingStoneOracle()

    def act(obs: object) -> np.ndarray:
        return oracle.act(env) if policy == "oracle" else np.zeros(env.action_space.shape)

    try:
        episodes = [run_episode(env, act, seed) for seed in seeds]
    finally:
        env.close()
    return {"return_mean": statistics.mean(e.episode_return for e in episodes),
            "distance_mean_m": statistics.mean(float(e.info["distance_travelled_m"])
                                               for e in episodes),
            "success_rate": statistics.mean(bool(e.info["success"]) for e in episodes),
            "episodes": len(seeds)}


def references(args: argparse.Namespace, root: Path) -> dict:
    path = root / f"{args.task}-references.json"
    if path.is_file():
        return json.loads(path.read_text())
    out = {}
    courses = {"training_time": evaluation_seeds(args.eval_seed, args.eval_episodes),
               "final": episode_seeds(args.final_seed, args.final_episodes)}
    policies = ("oracle", "action0") if args.task in ORACLE_COURSES else ("action0",)
    for policy in policies:
        out[policy] = {name: run_policy(args.task, policy, seeds, args.engine)
                       for name, seeds in courses.items()}
        print(f"{args.task} {policy}: {out[policy]}", flush=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


def final_evaluation(run_dir: Path, args: argparse.Namespace, time_limit_s: float) -> dict:
    path = run_dir / "final_eval.json"
    if path.is_file():
        found = json.loads(path.read_text())
        if found["iteration"] == _last_iteration(run_dir) and found["episodes"] == \
                args.final_episodes and found["seed"] == args.final_seed:
            return found
    summary = evaluate_run(run_dir, episodes=args.final_episodes, seed=args.final_seed,
                           time_limit_s=time_limit_s, write=False)
    found = {"iteration": summary.iteration, "episodes": summary.episodes,
             "seed": summary.seed, "success_rate": summary.success_rate,
             "distance_mean_m": summary.distance_mean_m, "return_mean": summary.return_mean,
             "termination_counts": summary.termination_counts}
    path.write_text(json.dumps(found, indent=1) + "\n")
    return found


def _last_iteration(run_dir: Path) -> int:
    return int(read_metrics(run_dir / "metrics.csv")[-1]["iteration"])


def core_hours(run_dir: Path) -> float:
    """Training wall time of one single-process run (one core), from its metrics."""
    return float(read_metrics(run_dir / "metrics.csv")[-1]["wall_s"]) / 3600.0


def _mean_se(values: list[float]) -> tuple[float, float]:
    se = statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else math.nan
    return statistics.mean(values), se


def print_status(args: argparse.Namespace) -> int:
    """Per run folder of --task under --root: episodes against --episodes, training hours,
    the pace and what is left at that pace, the latest and the best evaluation."""
    runs = sorted(args.root.glob(f"{args.task}-*-s*/metrics.csv"))
    if not runs:
        print(f"no runs of {args.task} under {args.root}")
        return 0
    for path in runs:
        rows = read_metrics(path)
        last = rows[-1]
        evals = [r for r in rows if math.isfinite(r.get("eval_return_mean", math.nan))]
        episodes, wall_h = int(last["episodes"]), float(last["wall_s"]) / 3600.0
        left_h = (args.episodes - episodes) * wall_h / episodes if episodes else math.nan
        line = (f"{path.parent.name}: {episodes}/{args.episodes} episodes, {wall_h:.2f} h, "
                f"{episodes / wall_h if wall_h else math.nan:.0f} episodes/h, "
                f"{max(left_h, 0.0):.2f} h left at this pace")
        if evals:
            e = evals[-1]
            best = max(evals, key=lambda r: r["eval_distance_mean_m"])
            line += (f"; eval at {int(e['episodes'])}: distance {e['eval_distance_mean_m']:.2f} m"
                     f", success {e['eval_success_rate']:.2f}; best distance "
                     f"{best['eval_distance_mean_m']:.2f} m at {int(best['episodes'])}")
        print(line)
    return 0


def curve_summary(run_dir: Path) -> dict:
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
            mean, se = _mean_se(values)
            parts.append(f"{label} {mean:+.3f} +- {se:.3f}")
        out.append(f"- {algo} ({len(curves)} seeds): " + "; ".join(parts))
    seeds = sorted(s for a, s in by_run if a == "piars" and ("ars_e2e", s) in by_run)
    if len(seeds) >= 2:
        key = "second_half_mean_m"
        diffs = [by_run["piars", s][key] - by_run["ars_e2e", s][key] for s in seeds]
        mean, se = _mean_se(diffs)
        out.append(f"- PI-ARS minus ARS, second-half mean, seed by seed (seeds "
                   f"{', '.join(seeds)}): " + ", ".join(f"{d:+.3f}" for d in diffs)
                   + f"; {mean:+.3f} +- {se:.3f}")
    return "\n".join(out) + "\n"


def _terminations(counts: dict[str, int]) -> str:
    """"reason n, ..." from the most frequent down (ties in the order the evaluation met them)."""
    return ", ".join(f"{reason} {n}" for reason, n in sorted(counts.items(), key=lambda kv: -kv[1]))


def markdown_report(data: dict) -> str:
    """The campaign's results (the --json file) as Markdown, per task: every run's final policy
    on the final courses, the oracle's and action 0's figures there, and PI-ARS minus ARS seed
    by seed."""
    out = []
    for task in sorted({r["task"] for r in data.get("runs", [])}):
        runs = sorted((r for r in data["runs"] if r["task"] == task),
                      key=lambda r: (r["algo"] != "piars", r["seed"]))
        first = runs[0]
        out += [f"**{task}**: {first['directions']} directions, top {first['top']}, step size "
                f"{first['step_size']}, noise {first['noise_std']}; final policies on "
                f"{data['settings'][task]['final_episodes']} courses never trained on", "",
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
            per_seed = ", ".join(
                f"{by['piars', s]['final_distance_m'] - by['ars_e2e', s]['final_distance_m']:+.3f}"
                for s in paired["seeds"])
            out += ["", f"PI-ARS minus ARS over seeds {paired['seeds']}: distance "
                    f"{paired['distance_diff_mean']:+.3f} +- {paired['distance_diff_se']:.3f} m "
                    f"(s.e.; per seed {per_seed}), success rate "
                    f"{paired['success_diff_mean']:+.3f} +- {paired['success_diff_se']:.3f}."]
        out.append("")
    return "\n".join(out) + ("\n" if out else "")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="UnevenSteppingStones")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--algos", nargs="+", choices=ALGOS, default=list(ALGOS))
    p.add_argument("--episodes", type=int, default=5000, help="training episodes per run")
    p.add_argument("--directions", type=int, default=4)
    p.add_argument("--top", type=int, default=2)
    p.add_argument("--step-size", type=float, default=0.005)
    p.add_argument("--noise-std", type=float, default=0.02)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--final-episodes", type=int, default=50)
    p.add_argument("--final-seed", type=int, default=2000)
    p.add_argument("--engine", default="mujoco")
    p.add_argument("--lanes", type=int, default=os.cpu_count() or 1)
    p.add_argument("--root", type=Path, default=Path("runs/campaign"))
    p.add_argument("--figures", type=Path, default=Path("docs/figures"))
    p.add_argument("--json", type=Path, default=Path("docs/results/campaign.json"))
    p.add_argument("--train-only", action="store_true", help="stop after step 1")
    p.add_argument("--status", action="store_true",
                   help="print where each run of --task stands (from its metrics.csv) and stop")
    p.add_argument("--report", action="store_true",
                   help="print the --json file's results as Markdown tables and stop")
    p.add_argument("--curves", action="store_true",
                   help="print what the evaluation curves of --task's runs under --root do "
                        "(start, second-half mean, slopes) and stop")
    args = p.parse_args(argv)
    if args.status:
        return print_status(args)
    if args.report:
        print(markdown_report(json.loads(args.json.read_text())), end="")
        return 0
    if args.curves:
        print(curves_report(args.root, args.task), end="")
        return 0
    args.root.mkdir(parents=True, exist_ok=True)
    check_disjoint(args, args.episodes)

    horizon = horizon_steps(args.task)
    control_dt_s = 0.05  # the tasks' policy step
    every = max(1, MAX_EPISODES_BETWEEN_EVALUATIONS // (2 * args.directions))
    train_args = argparse.Namespace(
        directions=args.directions, top=args.top, eval_every=every,
        eval_episodes=args.eval_episodes, eval_seed=args.eval_seed, step_size=args.step_size,
        noise_std=args.noise_std, episodes=args.episodes,
        extra_overrides=[f"eval.max_episode_steps={horizon}", f"env.kwargs.engine={args.engine}"])
    jobs = [(args.task, algo, seed) for seed in args.seeds for algo in args.algos]
    start = time.perf_counter()
    with ThreadPoolExecutor(max_workers=args.lanes) as pool:
        run_dirs = list(pool.map(lambda job: piars_vs_ars.run_one(args.root, *job, train_args),
                                 jobs))
    print(f"training done in {time.perf_counter() - start:.0f} s", flush=True)
    if args.train_only:
        return 0

    time_limit_s = horizon * control_dt_s
    with ThreadPoolExecutor(max_workers=args.lanes) as pool:
        finals = list(pool.map(lambda d: final_evaluation(d, args, time_limit_s), run_dirs))
    refs = references(args, args.root)

    # the figure, from the run folders
    args.figures.mkdir(parents=True, exist_ok=True)
    out = args.figures / f"campaign_{args.task}.png"
    # one panel per metric, each with the oracle's and action 0's figure on the same courses
    metrics = {"distance": "distance_mean_m", "success": "success_rate", "return": "return_mean"}
    lines = [f"{metric}:{name}={refs[name]['training_time'][key]:.3f}"
             for metric, key in metrics.items() for name in ("oracle", "action0") if name in refs]
    subprocess.run([sys.executable, "-m", "piars.cli", "plot", *map(str, run_dirs),
                    "--out", str(out), "--metric", *metrics, "--title",
                    f"{args.task}: {len(args.seeds)} seeds, {args.directions} directions, "
                    f"{args.eval_episodes} fixed courses at {time_limit_s:.0f} s",
                    *(x for line in lines for x in ("--reference", line))], check=True)

    runs = []
    for (task, algo, seed), run_dir, final in zip(jobs, run_dirs, finals, strict=True):
        cfg = read_yaml(run_dir / "config.yaml")
        runs.append({"task": task, "algo": algo, "seed": seed,
                     "episodes": int(read_metrics(run_dir / "metrics.csv")[-1]["episodes"]),
                     "directions": cfg["ars"]["num_directions"],
                     "top": cfg["ars"]["top_directions"],
                     "step_size": cfg["ars"]["step_size"], "noise_std": cfg["ars"]["noise_std"],
                     "final_distance_m": final["distance_mean_m"],
                     "final_success_rate": final["success_rate"],
                     "final_return": final["return_mean"],
                     "final_termination_counts": final.get("termination_counts", {}),
                     "core_hours": round(core_hours(run_dir), 3), "run_dir": run_dir.name})
    paired = []
    by = {(r["algo"], r["seed"]): r for r in runs}
    seeds = [s for s in args.seeds if ("piars", s) in by and ("ars_e2e", s) in by]
    if len(seeds) >= 2:
        diff_d = [by["piars", s]["final_distance_m"] - by["ars_e2e", s]["final_distance_m"]
                  for s in seeds]
        diff_s = [by["piars", s]["final_success_rate"] - by["ars_e2e", s]["final_success_rate"]
                  for s in seeds]
        (dm, dse), (sm, sse) = _mean_se(diff_d), _mean_se(diff_s)
        paired.append({"task": args.task, "distance_diff_mean": dm, "distance_diff_se": dse,
                       "success_diff_mean": sm, "success_diff_se": sse, "seeds": seeds})
        print(f"PAIRED task={args.task} piars-ars_e2e distance={dm:+.3f} +- {dse:.3f} m "
              f"success={sm:+.3f} +- {sse:.3f} seeds={len(seeds)}")
    for r in runs:
        print(f"RUN task={r['task']} algo={r['algo']} seed={r['seed']} "
              f"episodes={r['episodes']} final_distance_m={r['final_distance_m']:.3f} "
              f"final_success_rate={r['final_success_rate']:.2f} core_hours={r['core_hours']:.2f}")

    # merge this task's entries into the JSON file, keeping the other tasks'
    data = json.loads(args.json.read_text()) if args.json.is_file() else {}
    data["runs"] = [r for r in data.get("runs", []) if r["task"] != args.task] + runs
    data["paired"] = [r for r in data.get("paired", []) if r["task"] != args.task] + paired
    data.setdefault("references", {})[args.task] = refs
    data.setdefault("settings", {})[args.task] = {
        "eval_seed": args.eval_seed, "eval_episodes": args.eval_episodes,
        "eval_every_iterations": every, "final_seed": args.final_seed,
        "final_episodes": args.final_episodes, "time_limit_s": time_limit_s,
        "engine": args.engine, "command": " ".join(["python", "benchmarks/campaign.py",
                                                    *(argv or sys.argv[1:])])}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.json} and {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
