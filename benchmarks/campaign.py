"""The learning campaign of docs/RESULTS.md: PI-ARS against end-to-end ARS, same network.

    OPENBLAS_NUM_THREADS=1 python benchmarks/campaign.py --task UnevenSteppingStones \
        --seeds 0 1 2 --episodes 5000 --directions 4 --top 2 --step-size 0.005 \
        --root runs/campaign --figures docs/figures --json docs/results/campaign.json

Steps, each resumable and each skipped when its output is already there:
1. Training: every (algorithm, seed) with `piars.experiment.campaign.run_one` (the quick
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

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402

from piars.config import read_yaml  # noqa: E402
from piars.envs import POLICY_DT_S, default_episode_steps, registered_camera_layout  # noqa: E402
from piars.envs.oracle import SensorLimitedOracle, SteppingStoneOracle  # noqa: E402
from piars.envs.sensors.cameras import default_cameras  # noqa: E402
from piars.experiment.campaign import (  # noqa: E402
    PRESETS,
    RunSettings,
    algo_env_id,
    core_hours,
    curves_report,
    markdown_report,
    paired_differences,
    run_one,
    status_lines,
    task_env_id,
)
from piars.experiment.evaluate import episode_seeds, evaluate_run  # noqa: E402
from piars.experiment.logger import read_metrics  # noqa: E402
from piars.runtime.episodes import run_episode  # noqa: E402
from piars.runtime.noise import STREAM_ENV, STREAM_EVAL, derive_seed  # noqa: E402
from piars.runtime.rollout import make_env  # noqa: E402

ALGOS = tuple(PRESETS)  # piars, ars_e2e and the privileged reference ars_scan
MAX_EPISODES_BETWEEN_EVALUATIONS = 250
# The scripted oracle plans footholds on stone courses only (on quincuncial piles it falls
# within 2 s, as action 0 does).
ORACLE_COURSES = ("UnevenSteppingStones", "EasySteppingStones", "FourStoneCourse")
REFERENCE_POLICIES = ("oracle", "sensor_oracle", "action0")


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


def horizon_steps(env_id: str) -> int:
    """The task's full time limit in policy steps (its registered max_episode_steps)."""
    return int(default_episode_steps(env_id))


def run_policy(env_id: str, policy: str, seeds: list[int], engine: str) -> dict:
    """The scripted oracle, the sensor-limited oracle (through the id's cameras) or action 0
    on `seeds` at the full time limit; the env's own cameras off."""
    env = make_env(env_id, {"engine": engine, "cameras": False}, None)
    oracle = (SensorLimitedOracle(cameras=default_cameras(layout=registered_camera_layout(env_id)))
              if policy == "sensor_oracle" else SteppingStoneOracle())

    def act(obs: object) -> np.ndarray:
        return oracle.act(env) if policy != "action0" else np.zeros(env.action_space.shape)

    try:
        episodes = [run_episode(env, act, seed) for seed in seeds]
    finally:
        env.close()
    return {"return_mean": statistics.mean(e.episode_return for e in episodes),
            "distance_mean_m": statistics.mean(float(e.info["distance_travelled_m"])
                                               for e in episodes),
            "success_rate": statistics.mean(bool(e.info["success"]) for e in episodes),
            "episodes": len(seeds)}


def final_task(args: argparse.Namespace) -> str:
    return args.final_task or args.task


def references(args: argparse.Namespace, root: Path) -> dict:
    """Each reference policy on the training-time courses of --task and on the final courses
    of the final task, cached in ROOT/<task>-references.json."""
    path = root / f"{args.task}-references.json"
    if path.is_file():
        return json.loads(path.read_text())
    out = {}
    courses = {"training_time": (args.task, evaluation_seeds(args.eval_seed, args.eval_episodes)),
               "final": (final_task(args), episode_seeds(args.final_seed, args.final_episodes))}
    for policy in REFERENCE_POLICIES:
        out[policy] = {name: run_policy(task_env_id(task, args.env_version), policy, seeds,
                                        args.engine)
                       for name, (task, seeds) in courses.items()
                       if policy == "action0" or task in ORACLE_COURSES}
        print(f"{args.task} {policy}: {out[policy]}", flush=True)
    path.write_text(json.dumps({k: v for k, v in out.items() if v}, indent=1) + "\n")
    return json.loads(path.read_text())


def final_evaluation(run_dir: Path, algo: str, args: argparse.Namespace) -> dict:
    """The run's last policy on the final courses (the final task's id for its algorithm) at
    their full time limit, cached in RUN/final_eval.json."""
    env_id = algo_env_id(final_task(args), algo, args.env_version)
    path = run_dir / "final_eval.json"
    if path.is_file():
        found = json.loads(path.read_text())
        if found["iteration"] == _last_iteration(run_dir) and found["episodes"] == \
                args.final_episodes and found["seed"] == args.final_seed and \
                found.get("env_id", env_id) == env_id:  # files before --final-task: the task's
            return found
    time_limit_s = horizon_steps(env_id) * POLICY_DT_S
    summary = evaluate_run(run_dir, task=env_id, episodes=args.final_episodes,
                           seed=args.final_seed, time_limit_s=time_limit_s, write=False)
    found = {"iteration": summary.iteration, "episodes": summary.episodes,
             "seed": summary.seed, "env_id": env_id, "time_limit_s": time_limit_s,
             "success_rate": summary.success_rate,
             "distance_mean_m": summary.distance_mean_m, "return_mean": summary.return_mean,
             "termination_counts": summary.termination_counts}
    path.write_text(json.dumps(found, indent=1) + "\n")
    return found


def _last_iteration(run_dir: Path) -> int:
    return int(read_metrics(run_dir / "metrics.csv")[-1]["iteration"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="UnevenSteppingStones")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--algos", nargs="+", choices=ALGOS, default=["piars", "ars_e2e"],
                   help="ars_scan: the privileged reference, ARS on a true height scan "
                        "(default: piars ars_e2e)")
    p.add_argument("--episodes", type=int, default=5000, help="training episodes per run")
    p.add_argument("--directions", type=int, default=4)
    p.add_argument("--top", type=int, default=2)
    p.add_argument("--step-size", type=float, default=0.005)
    p.add_argument("--noise-std", type=float, default=0.02)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--final-episodes", type=int, default=50)
    p.add_argument("--final-seed", type=int, default=2000)
    p.add_argument("--final-task", default=None, metavar="TASK",
                   help="judge the final policies (and the references' final figures) on this "
                        "task's courses at its full time limit, e.g. FourStoneCourse after "
                        "training on EasySteppingStones (default: --task)")
    p.add_argument("--engine", default="mujoco")
    p.add_argument("--set", dest="extra_overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="a config override for every run (e.g. "
                   "pi.steps_per_iteration=20); repeatable")
    p.add_argument("--set-for", dest="algo_overrides", nargs=2, action="append", default=[],
                   metavar=("ALGO", "KEY=VALUE"), help="a config override for one algorithm's "
                   "runs (e.g. piars pi.steps_per_iteration=20); repeatable")
    p.add_argument("--env-version", default=None, metavar="vN",
                   help="the task's version (its camera layout): default the newest, v1; the "
                        "first campaign ran on v0")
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
        print("\n".join(status_lines(args.root, args.task, args.episodes)))
        return 0
    if args.report:
        print(markdown_report(json.loads(args.json.read_text())), end="")
        return 0
    if args.curves:
        print(curves_report(args.root, args.task), end="")
        return 0
    if args.final_task is not None:
        task_env_id(args.final_task, args.env_version)  # a bad name, before anything runs
        if args.engine != "mujoco":
            raise SystemExit("--final-task: evaluates on the final task's defaults, whose engine "
                             "is mujoco; allowed with --engine mujoco only")
    args.root.mkdir(parents=True, exist_ok=True)
    check_disjoint(args, args.episodes)

    horizon = horizon_steps(task_env_id(args.task, args.env_version))
    every = max(1, MAX_EPISODES_BETWEEN_EVALUATIONS // (2 * args.directions))
    settings = RunSettings(
        directions=args.directions, top=args.top, episodes=args.episodes, eval_every=every,
        eval_episodes=args.eval_episodes, eval_seed=args.eval_seed, step_size=args.step_size,
        noise_std=args.noise_std, env_version=args.env_version,
        algo_overrides=tuple((algo, kv) for algo, kv in args.algo_overrides),
        extra_overrides=(f"eval.max_episode_steps={horizon}", f"env.kwargs.engine={args.engine}",
                         *args.extra_overrides))
    jobs = [(args.task, algo, seed) for seed in args.seeds for algo in args.algos]
    start = time.perf_counter()
    with ThreadPoolExecutor(max_workers=args.lanes) as pool:
        run_dirs = list(pool.map(lambda job: run_one(args.root, *job, settings), jobs))
    print(f"training done in {time.perf_counter() - start:.0f} s", flush=True)
    if args.train_only:
        return 0

    time_limit_s = horizon * POLICY_DT_S
    with ThreadPoolExecutor(max_workers=args.lanes) as pool:
        finals = list(pool.map(lambda job, d: final_evaluation(d, job[1], args), jobs, run_dirs))
    refs = references(args, args.root)

    # the figure, from the run folders
    args.figures.mkdir(parents=True, exist_ok=True)
    out = args.figures / f"campaign_{args.task}.png"
    # one panel per metric, each with the oracle's and action 0's figure on the same courses
    metrics = {"distance": "distance_mean_m", "success": "success_rate", "return": "return_mean"}
    lines = [f"{metric}:{name}={refs[name]['training_time'][key]:.3f}"
             for metric, key in metrics.items() for name in REFERENCE_POLICIES
             if "training_time" in refs.get(name, {})]
    # every run of the task under --root, this invocation's algorithms and earlier ones'
    plotted = sorted(d for d in args.root.glob(f"{args.task}-*-s*") if (d / "done").is_file())
    subprocess.run([sys.executable, "-m", "piars.cli", "plot", *map(str, plotted),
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
    for r in runs:
        print(f"RUN task={r['task']} algo={r['algo']} seed={r['seed']} "
              f"episodes={r['episodes']} final_distance_m={r['final_distance_m']:.3f} "
              f"final_success_rate={r['final_success_rate']:.2f} core_hours={r['core_hours']:.2f}")

    # merge this task's entries into the JSON file: this invocation's algorithms replace their
    # own runs of the task, the other algorithms' runs (another invocation's) and tasks stay
    data = json.loads(args.json.read_text()) if args.json.is_file() else {}
    mine = {(args.task, algo) for algo in args.algos}
    data["runs"] = [r for r in data.get("runs", []) if (r["task"], r["algo"]) not in mine] + runs
    paired = paired_differences(data["runs"], args.task)
    for pair in paired:
        print(f"PAIRED task={args.task} piars-{pair['baseline']} distance="
              f"{pair['distance_diff_mean']:+.3f} +- {pair['distance_diff_se']:.3f} m success="
              f"{pair['success_diff_mean']:+.3f} +- {pair['success_diff_se']:.3f} "
              f"seeds={len(pair['seeds'])}")
    data["paired"] = [r for r in data.get("paired", []) if r["task"] != args.task] + paired
    data.setdefault("references", {})[args.task] = refs
    data.setdefault("settings", {})[args.task] = {
        "eval_seed": args.eval_seed, "eval_episodes": args.eval_episodes,
        "eval_every_iterations": every, "final_seed": args.final_seed,
        "final_episodes": args.final_episodes, "time_limit_s": time_limit_s,
        "final_task": final_task(args),
        "final_time_limit_s": horizon_steps(task_env_id(final_task(args), args.env_version))
        * POLICY_DT_S,
        "engine": args.engine, "env_id": task_env_id(args.task, args.env_version),
        "command": " ".join(["python", "benchmarks/campaign.py", *(argv or sys.argv[1:])])}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.json} and {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
