"""Policies against a reference on the same courses, paired by course: `piars eval` JSON files.

    python benchmarks/paired_eval.py --reference runs/dagger/ablation-s0/mse/eval-pybullet.json \
        runs/student_ars/pilot-s005-pi20*/eval-pybullet.json [--json out.json]

Each file is what `piars eval RUN --episodes N --seed S --engine E` writes; all must hold the
same courses (task, engine, and the per-course seeds in the same order), or the comparison
stops with a one-line error naming the file. Per policy: success and mean distance with their
standard errors, and its difference from the reference course by course (mean +- standard
error of the per-course differences). Over the policies (the seeds of one set-up): the mean of
their per-policy differences, with the standard error across policies (n - 1 in the spread:
seeds, not courses, are the independent trials). Prints one line per policy, then `PAIRED
n=<policies> success_diff=<x> +- <se> distance_diff_m=<x> +- <se>`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml

from piars.experiment.stats import mean_stderr_scalar


def load_courses(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
        results = data["results"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SystemExit(f"{path}: not a `piars eval` JSON file ({err})") from None
    return {"task": data.get("task"), "engine": data.get("engine") or run_engine(data),
            "seeds": [r["seed"] for r in results],
            "success": np.array([float(r["success"]) for r in results]),
            "distance_m": np.array([r["distance_m"] for r in results])}


def run_engine(data: dict) -> str:
    """The engine of an evaluation that names none: its run's own (`env.kwargs.engine`)."""
    try:
        config = yaml.safe_load((Path(data["run_dir"]) / "config.yaml").read_text())
        return config["env"]["kwargs"]["engine"]
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return "unknown"


def same_courses(reference: dict, other: dict) -> str | None:
    """Why `other` is not on the reference's courses (None if it is)."""
    for key in ("task", "engine", "seeds"):
        if other[key] != reference[key]:
            return f"{key} differs from the reference's"
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reference", type=Path, required=True, help="the reference's eval JSON")
    p.add_argument("policies", type=Path, nargs="+", help="the compared policies' eval JSONs")
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = p.parse_args(argv)

    reference = load_courses(args.reference)
    rows = []
    for path in args.policies:
        other = load_courses(path)
        if (why := same_courses(reference, other)) is not None:
            print(f"{path}: {why} ({args.reference})", file=sys.stderr)
            return 2
        row = {"file": str(path)}
        for key in ("success", "distance_m"):
            row[key] = mean_stderr_scalar(other[key])
            row[f"{key}_diff"] = mean_stderr_scalar(other[key] - reference[key])
        rows.append(row)

    ref_success, ref_distance = (mean_stderr_scalar(reference[k]) for k in ("success",
                                                                              "distance_m"))
    print(f"reference {args.reference}: success {ref_success[0]:.2f} +- {ref_success[1]:.2f}, "
          f"distance {ref_distance[0]:.2f} +- {ref_distance[1]:.2f} m "
          f"({len(reference['seeds'])} courses, {reference['engine']})")
    for row in rows:
        print(f"{row['file']}: success {row['success'][0]:.2f} +- {row['success'][1]:.2f}, "
              f"distance {row['distance_m'][0]:.2f} +- {row['distance_m'][1]:.2f} m; minus the "
              f"reference, by course: success {row['success_diff'][0]:+.2f} +- "
              f"{row['success_diff'][1]:.2f}, distance {row['distance_m_diff'][0]:+.2f} +- "
              f"{row['distance_m_diff'][1]:.2f} m")
    success_diff = mean_stderr_scalar([row["success_diff"][0] for row in rows])
    distance_diff = mean_stderr_scalar([row["distance_m_diff"][0] for row in rows])
    print(f"PAIRED n={len(rows)} success_diff={success_diff[0]:+.3f} +- {success_diff[1]:.3f} "
          f"distance_diff_m={distance_diff[0]:+.3f} +- {distance_diff[1]:.3f}")
    if args.json is not None:
        args.json.write_text(json.dumps({
            "reference": str(args.reference), "engine": reference["engine"],
            "courses": len(reference["seeds"]), "policies": rows,
            "success_diff": success_diff, "distance_diff_m": distance_diff}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
