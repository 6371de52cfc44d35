"""Ship a campaign's best PI-ARS policy for a task inside the package (--pretrained NAME).

    OPENBLAS_NUM_THREADS=1 python benchmarks/ship_policy.py --task UnevenSteppingStones \
        --root runs/campaign --json docs/results/campaign.json --check-episodes 5

1. The best run (`piars.experiment.campaign.best_run`): among the task's PI-ARS runs in the
   `--json` file (written by `benchmarks/campaign.py`), the one with the highest final success
   rate, then the longest final distance, on the campaign's final courses.
2. Its latest policy goes into `piars/pretrained/<name>` (`piars.experiment.pretrained`), with
   its campaign figures in `policy.json`.
3. The check: the shipped policy, loaded from the package as `piars eval --pretrained` loads
   it, on the first `--check-episodes` of the final courses with this checkout's code. Its
   figures go into `policy.json` and into the `--json` file's `shipped` entry for the task, so
   `tests/test_shipped_policy.py` can repeat them. (They can differ from the run's own final
   figures: fewer courses, and the checkout's code may have changed since the campaign ran.)

A run outside the campaign (the DAgger student, docs/DAGGER.md) ships with `--run RUN_DIR
--name NAME`: its check is `--check-episodes` of the final courses (seed `--final-seed`, at
`--time-limit-s`), recorded in its own `policy.json` only.

    OPENBLAS_NUM_THREADS=1 python benchmarks/ship_policy.py --run runs/dagger/stones-margin2-s0 \
        --name uneven_stepping_stones_student --check-episodes 50 --description "..."

Prints `SHIPPED name=<name> source_run=<run> check_distance_m=<x> check_success_rate=<x>`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from piars.runtime.threads import limit_threads

limit_threads()

from piars.experiment.campaign import best_run  # noqa: E402
from piars.experiment.evaluate import evaluate_run  # noqa: E402
from piars.experiment.pretrained import (  # noqa: E402
    package_policy,
    package_size_bytes,
    pretrained_name,
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="UnevenSteppingStones")
    p.add_argument("--root", type=Path, default=Path("runs/campaign"),
                   help="the campaign's run folders")
    p.add_argument("--json", type=Path, default=Path("docs/results/campaign.json"))
    p.add_argument("--check-episodes", type=int, default=5)
    p.add_argument("--pretrained-root", type=Path, default=None,
                   help="where to ship (default: the package's piars/pretrained)")
    p.add_argument("--run", type=Path, default=None,
                   help="ship this run folder instead of the campaign's best (needs --name)")
    p.add_argument("--name", default=None, help="the shipped name (with --run)")
    p.add_argument("--final-seed", type=int, default=2000,
                   help="with --run: the seed stream of the check courses")
    p.add_argument("--time-limit-s", type=float, default=40.0,
                   help="with --run: the check courses' time limit")
    p.add_argument("--description", default=None,
                   help="with --run: the shipped config's description (default: the run's)")
    args = p.parse_args(argv)
    if (args.run is None) != (args.name is None):
        p.error("--run and --name go together (a run outside the campaign needs a name)")
    if args.run is not None:
        return ship_run(args)

    data = json.loads(args.json.read_text())
    best = best_run(data, args.task)
    settings = data["settings"][args.task]
    env_id = settings.get("env_id", f"piars/{args.task}-v0")  # (the first campaign's: v0)
    name = pretrained_name(env_id)
    info = {"task": env_id, "seed": best["seed"],
            "training_episodes": best["episodes"],
            "final_courses": {"seed": settings["final_seed"],
                              "episodes": settings["final_episodes"],
                              "time_limit_s": settings["time_limit_s"]},
            "final_distance_m": best["final_distance_m"],
            "final_success_rate": best["final_success_rate"],
            "results": str(args.json)}
    description = (f"PI-ARS seed {best['seed']} of the campaign in {args.json}: "
                   f"{best['episodes']} training episodes on {env_id}, "
                   f"{best['directions']} directions, top {best['top']}, step size "
                   f"{best['step_size']}, noise {best['noise_std']}; on the "
                   f"{settings['final_episodes']} final courses {best['final_distance_m']:.2f} m, "
                   f"success {best['final_success_rate']:.2f}")
    dest = package_policy(args.root / best["run_dir"], name, root=args.pretrained_root,
                          info=info, description=description)

    summary, check = check_shipped(dest, args.check_episodes, settings["final_seed"],
                                   settings["time_limit_s"])
    data.setdefault("shipped", {})[args.task] = {"name": name, "source_run": best["run_dir"],
                                                 "check": check}
    args.json.write_text(json.dumps(data, indent=1) + "\n")
    size_mb = package_size_bytes(dest) / 1e6
    print(f"SHIPPED name={name} source_run={best['run_dir']} "
          f"check_distance_m={summary.distance_mean_m:.3f} "
          f"check_success_rate={summary.success_rate:.2f} size_mb={size_mb:.2f}")
    return 0


def check_shipped(dest: Path, episodes: int, seed: int, time_limit_s: float):
    """Evaluate the shipped policy at `dest` as `--pretrained` loads it, on the first
    `episodes` courses of `seed`; record the figures in its policy.json."""
    summary = evaluate_run(dest, episodes=episodes, seed=seed, time_limit_s=time_limit_s,
                           write=False)
    check = {"episodes": episodes, "seed": seed, "time_limit_s": time_limit_s,
             "distance_mean_m": summary.distance_mean_m, "success_rate": summary.success_rate,
             "distances_m": [r.distance_m for r in summary.results],
             "successes": [bool(r.success) for r in summary.results],
             "termination_counts": summary.termination_counts}
    record = json.loads((dest / "policy.json").read_text())
    record["check"] = check
    (dest / "policy.json").write_text(json.dumps(record, indent=1) + "\n")
    return summary, check


def ship_run(args: argparse.Namespace) -> int:
    """Ship one run folder (not chosen from a campaign) under --name, checked on its own."""
    config = yaml.safe_load((args.run / "config.yaml").read_text())
    info = {"task": config["env"]["id"], "seed": config["seed"],
            "final_courses": {"seed": args.final_seed, "episodes": args.check_episodes,
                              "time_limit_s": args.time_limit_s}}
    dest = package_policy(args.run, args.name, root=args.pretrained_root, info=info,
                          description=args.description)
    summary, _ = check_shipped(dest, args.check_episodes, args.final_seed, args.time_limit_s)
    size_mb = package_size_bytes(dest) / 1e6
    print(f"SHIPPED name={args.name} source_run={args.run.name} "
          f"check_distance_m={summary.distance_mean_m:.3f} "
          f"check_success_rate={summary.success_rate:.2f} size_mb={size_mb:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
