"""`piars plot`: mean and standard error of the evaluation curves across trials.

Each run folder contributes its evaluation curves (the unperturbed policy's mean return,
distance travelled and success rate against training episodes, from ``metrics.csv``). Runs are
grouped by algorithm (the ``algo`` of their ``config.yaml``; ``--group-by`` picks another
field). Within a group every curve is read as a step function (the latest evaluation at or
before each point) on a common grid of training episodes that stops where the shortest run of
the group stops, so each point averages every trial. The figure shows the mean and +-1 standard
error (sample standard deviation / sqrt(n)) per group, one panel per ``--metric`` (return,
distance, success), with optional reference lines (the scripted oracle, action 0), and is
written as PNG and SVG; the numbers behind it go to a JSON file beside them, all three metrics
on the same grid, since a return alone cannot tell a policy that crosses from one that walks
far and falls. Runs of different tasks (``env.id``) are never averaged or drawn on one axis:
each task gets its own row of panels. With one run in a group there is no standard error: the
curve is the run itself, and the axis says so. The files go to ``--out``, by default
``comparison.png`` in the folder that holds the runs (a sweep's folder for its trials).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from matplotlib.figure import Figure

from piars.envs.height_scan import scanned_task_id
from piars.errors import ConfigError
from piars.experiment.logger import read_metrics
from piars.experiment.stats import mean_stderr

GRID_POINTS = 200
DEFAULT_OUT_NAME = "comparison.png"
OUT_SUFFIXES = (".png", ".svg", ".json")  # all three are written, whichever --out names
# --metric name -> (axis label, the summary's keys of its mean and standard-error curves)
METRICS = {
    "return": ("evaluation return", "mean", "stderr"),
    "distance": ("distance travelled, m", "distance_mean_m", "distance_stderr_m"),
    "success": ("success rate", "success_rate_mean", "success_rate_stderr"),
}


@dataclass
class RunCurve:
    run_dir: Path
    group: str
    task: str             # env.id of the run
    episodes: np.ndarray  # training episodes at each evaluation
    returns: np.ndarray   # mean evaluation return there
    successes: np.ndarray  # success rate there (NaN: no success signal, or an older run)
    distances_m: np.ndarray  # mean distance travelled there (NaN: an older run)


def _config_field(config: dict, dotted: str) -> str:
    value: object = config
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            raise ConfigError(f"--group-by {dotted!r} is not a field of the run configs "
                              "(allowed: a dotted config path such as algo or env.id)")
        value = value[part]
    return str(value)


def read_run_curve(run_dir: Path, group_by: str = "algo") -> RunCurve:
    config_path = run_dir / "config.yaml"
    metrics_path = run_dir / "metrics.csv"
    if not config_path.is_file() or not metrics_path.is_file():
        raise ConfigError(f"RUN_DIR {str(run_dir)!r} is not a run folder (it needs config.yaml "
                          "and metrics.csv)")
    config = yaml.safe_load(config_path.read_text()) or {}
    group = _config_field(config, group_by)
    env = config.get("env") if isinstance(config, dict) else None
    task = str(env.get("id", "?")) if isinstance(env, dict) else "?"
    if (courses := scanned_task_id(task)) is not None:  # the privileged reference: same courses
        task, group = courses, f"{group} (height scan)"
    rows = [r for r in read_metrics(metrics_path)
            if math.isfinite(r.get("eval_return_mean", math.nan))]
    if not rows:
        raise ConfigError(f"RUN_DIR {str(run_dir)!r} has no evaluation rows yet "
                          "(eval_return_mean is empty)")
    return RunCurve(run_dir, group, task, np.array([r["episodes"] for r in rows], dtype=float),
                    np.array([r["eval_return_mean"] for r in rows], dtype=float),
                    np.array([r.get("eval_success_rate", math.nan) for r in rows], dtype=float),
                    np.array([r.get("eval_distance_mean_m", math.nan) for r in rows],
                             dtype=float))


def aggregate(curves: list[RunCurve]) -> dict[str, dict[str, list[float] | int]]:
    """Per group: grid of episodes, mean, standard error and the number of runs. Runs of
    different tasks are never one group: with several tasks a group is named "GROUP on TASK"."""
    tasks = {c.task for c in curves}
    groups: dict[str, list[RunCurve]] = {}
    for curve in curves:
        key = curve.group if len(tasks) == 1 else f"{curve.group} on {curve.task}"
        groups.setdefault(key, []).append(curve)
    out = {}
    for name, members in sorted(groups.items()):
        start = max(float(c.episodes[0]) for c in members)
        stop = min(float(c.episodes[-1]) for c in members)
        grid = np.linspace(start, stop, GRID_POINTS) if stop > start else np.array([stop])
        # latest evaluation at or before each grid point
        latest = [np.searchsorted(c.episodes, grid, side="right") - 1 for c in members]
        mean, se = mean_stderr(np.stack([c.returns[i] for c, i in zip(members, latest,
                                                                            strict=True)]))
        success, success_se = mean_stderr(np.stack([c.successes[i] for c, i in
                                                     zip(members, latest, strict=True)]))
        distance, distance_se = mean_stderr(np.stack([c.distances_m[i] for c, i in
                                                       zip(members, latest, strict=True)]))
        out[name] = {"episodes": grid.tolist(), "mean": mean.tolist(), "stderr": se.tolist(),
                     "runs": len(members), "task": members[0].task, "final_mean": float(mean[-1]),
                     "final_stderr": float(se[-1]),
                     "success_rate_mean": _finite_or_none(success),
                     "success_rate_stderr": _finite_or_none(success_se),
                     "final_success_rate": _finite_or_none(success[-1:])[0],
                     "final_success_rate_stderr": _finite_or_none(success_se[-1:])[0],
                     "distance_mean_m": _finite_or_none(distance),
                     "distance_stderr_m": _finite_or_none(distance_se),
                     "final_distance_m": _finite_or_none(distance[-1:])[0],
                     "final_distance_stderr_m": _finite_or_none(distance_se[-1:])[0],
                     "run_dirs": [str(c.run_dir) for c in members]}
    return out


def _finite_or_none(values: np.ndarray) -> list[float | None]:
    """NaN (no success signal) as None, so the JSON stays strict."""
    return [float(v) if math.isfinite(v) else None for v in values]


def parse_references(values: list[str] | None, default_label: str = "oracle",
                     default_metric: str = "return") -> list[tuple[str, str, float]]:
    """``--reference`` values, each ``[METRIC:][LABEL=]VALUE``, as (metric, label, value):
    the metric defaults to `default_metric`, the label to `default_label`."""
    references = []
    for text in values or []:
        metric, sep, rest = text.partition(":")
        if not sep or metric not in METRICS:
            metric, rest = default_metric, text
        label, _, number = rest.rpartition("=") if "=" in rest else (default_label, "", rest)
        try:
            references.append((metric, label, float(number)))
        except ValueError:
            raise ConfigError(f"--reference {text!r}: expected [METRIC:][LABEL=]NUMBER, for "
                              "example oracle=3.1 or distance:oracle=9.6 (METRIC: one of "
                              f"{', '.join(METRICS)})") from None
    return references


def plot_comparison(summary: dict, out_path: Path, title: str | None = None,
                    references: list[tuple[str, str, float]] | None = None,
                    metrics: tuple[str, ...] = ("return",)) -> list[Path]:
    """One panel per metric (mean +- s.e. per group, and the references of that metric)."""
    for metric in metrics:
        if metric not in METRICS:
            raise ConfigError(f"--metric {metric!r}: allowed {', '.join(METRICS)}")
    tasks = list(dict.fromkeys(str(g.get("task", "")) for g in summary.values()))
    fig = Figure(figsize=(7 if len(metrics) == 1 else 4.6 * len(metrics), 4.2 * len(tasks)),
                 dpi=120)
    # no pyplot: no global backend
    axes = np.asarray(fig.subplots(len(tasks), len(metrics), squeeze=False))
    styles = ("--", ":", "-.", (0, (5, 1)))
    panels = [(axes[r, c], task, metric) for r, task in enumerate(tasks)
              for c, metric in enumerate(metrics)]
    for ax, task, metric in panels:
        axis_label, mean_key, se_key = METRICS[metric]
        shown = {name: g for name, g in summary.items() if str(g.get("task", "")) == task}
        for name, g in shown.items():
            x = np.asarray(g["episodes"], dtype=float)
            m = np.array([np.nan if v is None else v for v in g[mean_key]], dtype=float)
            s = np.array([np.nan if v is None else v for v in g[se_key]], dtype=float)
            (line,) = ax.plot(x, m, lw=1.6, label=f"{name} (n={g['runs']})")
            ax.fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.2)
        lines = [(label, value) for m_name, label, value in references or [] if m_name == metric]
        for i, (label, value) in enumerate(lines):
            ax.axhline(value, color="k", ls=styles[i % len(styles)], lw=1.0, label=label)
        ax.set_xlabel("training episodes")
        singles = [g["runs"] == 1 for g in shown.values()]
        if all(singles):
            ax.set_ylabel(f"{axis_label} (one run)" if len(singles) == 1 else
                          f"{axis_label} (one run each)")
        elif any(singles):
            ax.set_ylabel(f"{axis_label} (mean +- s.e.; n=1: the run)")
        else:
            ax.set_ylabel(f"{axis_label} (mean +- s.e.)")
        if len(tasks) > 1:
            ax.set_title(task, fontsize="medium")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for suffix in (".png", ".svg"):
        path = out_path.with_suffix(suffix)
        fig.savefig(path)
        written.append(path)
    return written


def register_plot(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plot", help="mean and standard error of the evaluation curves across run folders",
        description="One curve per algorithm (or --group-by field), one panel per --metric; "
                    "PNG, SVG and JSON.")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", metavar="PATH", help="output file (.png; .svg and .json are written "
                   f"beside it) or folder; default: {DEFAULT_OUT_NAME} in the folder holding "
                   "the runs")
    p.add_argument("--group-by", default="algo", help="config field that names a curve")
    p.add_argument("--title", default=None)
    p.add_argument("--metric", nargs="+", choices=tuple(METRICS), default=["return"],
                   help="the panels: evaluation return, distance travelled (m), success rate")
    p.add_argument("--reference", action="append", metavar="[METRIC:][LABEL=]VALUE",
                   help="a horizontal reference line on the panel of METRIC (default: the "
                        "first --metric), e.g. oracle=3.1 or distance:action0=1.1 (the "
                        "scripted oracle's or action 0's figure on the evaluation courses); "
                        "repeat for several")
    p.add_argument("--reference-label", default="oracle",
                   help="label of a --reference given without one")
    p.set_defaults(func=cmd_plot)


def output_path(out: str | None, run_dirs: list[str]) -> Path:
    """Where `piars plot` writes: --out (a file, or a folder for comparison.png in it), by
    default beside the runs (the folder that holds them all)."""
    if out is None:
        parents = [os.path.abspath(Path(d).parent) for d in run_dirs]
        return Path(os.path.commonpath(parents)) / DEFAULT_OUT_NAME
    path = Path(out)
    if path.is_dir() or out.endswith(("/", os.sep)):
        return path / DEFAULT_OUT_NAME
    if path.suffix and path.suffix.lower() not in OUT_SUFFIXES:
        raise ConfigError(f"--out {out!r}: the figure is written as .png, .svg and .json "
                          f"(allowed: a name ending in {', '.join(OUT_SUFFIXES)}, or a folder)")
    return path.with_suffix(".png")


def cmd_plot(args: argparse.Namespace) -> int:
    out = output_path(args.out, args.run_dirs)
    curves = [read_run_curve(Path(d), args.group_by) for d in args.run_dirs]
    summary = aggregate(curves)
    metrics = tuple(args.metric)
    references = parse_references(args.reference, args.reference_label, metrics[0])
    written = plot_comparison(summary, out, args.title, references, metrics)
    json_path = out.with_suffix(".json")
    json_path.write_text(json.dumps(summary, indent=1) + "\n")
    if len({g["task"] for g in summary.values()}) > 1:
        print("runs of several tasks: one row of panels per task", file=sys.stderr)
    for name, g in summary.items():
        if g["runs"] == 1:
            print(f"{name}: n=1 final {g['final_mean']:.4g} (one run: no s.e.) at "
                  f"{g['episodes'][-1]:.0f} episodes")
            continue
        success = g["final_success_rate"]
        success_text = ("no success signal" if success is None else
                        f"success rate {success:.0%} +- {g['final_success_rate_stderr']:.0%}")
        if g["final_distance_m"] is not None:
            success_text += (f", distance {g['final_distance_m']:.3f} +- "
                             f"{g['final_distance_stderr_m']:.3f} m")
        print(f"{name}: n={g['runs']} final mean {g['final_mean']:.4g} +- "
              f"{g['final_stderr']:.2g} (s.e.), {success_text} at {g['episodes'][-1]:.0f} "
              f"episodes")
    print("wrote " + ", ".join(str(p) for p in [*written, json_path]))
    return 0
