"""Evaluate a run folder's policy on a task:

    piars eval RUN_DIR [--task ID] [--episodes N] [--seed S] [--time-limit-s T] [--engine E]

Each episode runs the latest checkpoint's policy exactly as the training rollouts did
(`piars.experiment.run_folder.load_trained_policy`), unperturbed, from its own environment seed.
Reported: success rate (the task's ``info["success"]`` at the end of the episode: the course
crossed, the goal reached), mean return with its standard error, distance travelled (straight
line from the start, m), episode length, and a count of termination reasons. A table goes to the
terminal and the JSON to ``RUN_DIR/eval.json`` (``eval-<task>.json`` with ``--task``,
``-<engine>`` added with ``--engine``: a piars task on the other physics engine).
Any registered task works as long as its observations match the training task's (for example a
stepping-stone policy on ``piars/FourStoneCourse-v1`` or ``piars/EasySteppingStones-v1``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from piars.config import check_env_id
from piars.envs import registered_camera_layout
from piars.envs.physics import ENGINES
from piars.errors import ConfigError
from piars.experiment.checkpoint import atomic_write_text
from piars.experiment.pretrained import resolve_run_dir
from piars.experiment.run_folder import TrainedPolicy, load_trained_policy, make_policy_env
from piars.nets.policy import observation_shapes
from piars.runtime.episodes import run_episode
from piars.runtime.noise import derive_seed
from piars.runtime.threads import limit_threads

# Seed stream of the evaluation episodes; far from the trainers' streams so they never collide.
STREAM_EVAL_CLI = 301


@dataclass
class EpisodeResult:
    seed: int
    episode_return: float
    steps: int
    success: bool
    distance_m: float
    termination_reason: str
    time_s: float


@dataclass
class EvalSummary:
    run_dir: str
    checkpoint: str
    iteration: int
    task: str
    episodes: int
    seed: int
    success_rate: float
    return_mean: float
    return_sem: float
    distance_mean_m: float
    distance_sem_m: float
    steps_mean: float
    termination_counts: dict[str, int]
    wall_s: float
    results: list[EpisodeResult] = field(default_factory=list)
    engine: str | None = None  # the physics engine, where --engine chose it

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def table(self) -> str:
        lines = [f"{self.task}: {self.episodes} episodes of {self.run_dir} "
                 f"(iteration {self.iteration}, seed {self.seed})",
                 f"  success rate       {self.success_rate:6.1%}",
                 f"  return             {self.return_mean:8.3f} +- {self.return_sem:.3f} (s.e.)",
                 f"  distance travelled {self.distance_mean_m:8.3f} +- {self.distance_sem_m:.3f} m",
                 f"  episode length     {self.steps_mean:8.1f} steps",
                 "  terminations:"]
        for reason, count in sorted(self.termination_counts.items(), key=lambda kv: -kv[1]):
            lines.append(f"    {reason:<20}{count:>5}")
        return "\n".join(lines)


def _sem(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    if values.size < 2:
        return 0.0 if values.size == 1 else math.nan
    return float(values.std(ddof=1) / math.sqrt(values.size))


def _mean(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else math.nan


def _json_safe(value: Any) -> Any:
    """NaN (no distance on a non-piars task) becomes null: strict JSON has no NaN."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def episode_seeds(seed: int, episodes: int) -> list[int]:
    return [derive_seed(seed, STREAM_EVAL_CLI, k) for k in range(episodes)]


def task_env_args(trained: TrainedPolicy, task: str | None, time_limit_s: float | None,
                  engine: str | None = None) -> tuple[str, dict[str, Any], int | None]:
    """(env id, kwargs, max_episode_steps): the training task's settings when it is the same
    task, else the task's defaults; ``time_limit_s`` overrides a piars task's time limit,
    ``engine`` its physics engine."""
    cfg = trained.config
    env_id = cfg.env.id if task is None else task
    if env_id == cfg.env.id:
        kwargs, max_steps = dict(cfg.env.kwargs), cfg.env.max_episode_steps
    else:
        kwargs, max_steps = {}, None
    if time_limit_s is not None:
        if not time_limit_s > 0:
            raise ConfigError(f"--time-limit-s: must be > 0, got {time_limit_s}")
        if not env_id.startswith("piars/"):
            raise ConfigError(f"--time-limit-s: only for piars/ tasks, not {env_id!r} "
                              "(its horizon is env.max_episode_steps)")
        kwargs["time_limit_s"] = float(time_limit_s)
        if max_steps is not None:  # the time limit decides, not the training horizon
            max_steps = None
    if engine is not None:
        if not env_id.startswith("piars/"):
            raise ConfigError(f"--engine: only for piars/ tasks, not {env_id!r}")
        if engine not in ENGINES:
            raise ConfigError(f"--engine={engine!r} is unknown (allowed: {', '.join(ENGINES)})")
        kwargs["engine"] = engine
    return env_id, kwargs, max_steps


def check_compatible(trained: TrainedPolicy, env: Any, env_id: str) -> None:
    """The task must give the observations the policy was trained on: the same shapes, and
    images from the same camera placement (a policy of one layout reads the other's images
    without error, and wrongly)."""
    trained_layout = registered_camera_layout(trained.env_id, dict(trained.config.env.kwargs))
    env_layout = getattr(getattr(env, "unwrapped", env), "camera_layout", None)
    if trained_layout is not None and env_layout is not None and trained_layout != env_layout:
        raise ConfigError(f"--task {env_id!r}: its cameras are laid out as {env_layout!r} but "
                          f"the policy was trained on {trained.env_id} ({trained_layout!r}); "
                          "evaluate it on a task id of the same version")
    want, _ = observation_shapes(trained.observation_space)
    have, _ = observation_shapes(env.observation_space)
    for key, shape in want.items():
        if tuple(have.get(key, ())) != tuple(shape):
            raise ConfigError(f"--task {env_id!r}: observation {key!r} has shape "
                              f"{have.get(key)} there but the policy was trained on {shape} "
                              f"({trained.env_id}); pick a task with the same cameras and stacks")


def evaluation_episode(trained: TrainedPolicy, env: Any, seed: int) -> EpisodeResult:
    """One episode of the trained policy; no success signal counts as a failure, no distance
    or time as NaN."""
    episode = run_episode(env, trained.act, seed)
    info = episode.info
    return EpisodeResult(seed, episode.episode_return, episode.steps,
                         bool(info.get("success", False)),
                         float(info.get("distance_travelled_m", math.nan)),
                         episode.termination_reason, float(info.get("time_s", math.nan)))


def evaluate_run(run_dir: Path | str, task: str | None = None, episodes: int = 10, seed: int = 0,
                 time_limit_s: float | None = None, write: bool = True,
                 progress: bool = False, engine: str | None = None) -> EvalSummary:
    """`episodes` seeded episodes of RUN_DIR's policy; ``progress``: a bar on stderr;
    ``engine``: a piars task on that physics engine instead of the training config's."""
    if episodes < 1:
        raise ConfigError(f"--episodes: must be >= 1, got {episodes}")
    if task is not None:
        check_env_id(task)
    trained = load_trained_policy(run_dir)
    env_id, kwargs, max_steps = task_env_args(trained, task, time_limit_s, engine)
    env = make_policy_env(env_id, kwargs, max_steps, trained.env_id)
    t0 = time.perf_counter()
    try:
        check_compatible(trained, env, env_id)
        results = []
        with tqdm(total=episodes, desc=f"eval {env_id}", unit="episode", file=sys.stderr,
                  disable=not progress, dynamic_ncols=True) as bar:
            for s in episode_seeds(seed, episodes):
                results.append(evaluation_episode(trained, env, s))
                bar.set_postfix(success=f"{np.mean([r.success for r in results]):.0%}",
                                refresh=False)
                bar.update()
    finally:
        env.close()
    returns = np.array([r.episode_return for r in results])
    distances = np.array([r.distance_m for r in results])
    counts: dict[str, int] = {}
    for r in results:
        counts[r.termination_reason] = counts.get(r.termination_reason, 0) + 1
    summary = EvalSummary(
        str(run_dir), str(trained.checkpoint), trained.iteration, env_id, episodes, seed,
        float(np.mean([r.success for r in results])), _mean(returns), _sem(returns),
        _mean(distances), _sem(distances), float(np.mean([r.steps for r in results])), counts,
        time.perf_counter() - t0, results, engine)
    if write:
        name = "eval" if task is None else f"eval-{env_id.replace('/', '_')}"
        name += "" if engine is None else f"-{engine}"
        name += ".json"
        text = json.dumps(_json_safe(summary.as_dict()), indent=1, allow_nan=False)
        atomic_write_text(Path(run_dir) / name, text + "\n")
    return summary


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "eval", help="success rate, return and terminations of a run's policy on a task",
        description="Evaluate the latest checkpoint of RUN_DIR; writes RUN_DIR/eval.json "
                    "(eval-<task>.json with --task; -<engine> added with --engine).")
    p.add_argument("run_dir", metavar="RUN_DIR", nargs="?")
    p.add_argument("--pretrained", metavar="NAME",
                   help="a policy shipped with piars instead of RUN_DIR (nothing is written)")
    p.add_argument("--task", metavar="ID", help="environment id (default: the training task)")
    p.add_argument("--episodes", type=int, default=10, metavar="N")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seeds the episode seeds")
    p.add_argument("--time-limit-s", type=float, metavar="T",
                   help="episode time limit of a piars task (default: the task's own)")
    p.add_argument("--engine", metavar="E", help="physics engine of a piars task (default: "
                   "the training config's): mujoco or pybullet")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_eval)


def cmd_eval(args: argparse.Namespace) -> int:
    limit_threads()  # this process rolls out: one BLAS and one torch thread, as a worker
    run_dir, shipped = resolve_run_dir(args.run_dir, args.pretrained)
    summary = evaluate_run(run_dir, args.task, args.episodes, args.seed, args.time_limit_s,
                           write=not shipped, progress=not args.no_progress,
                           engine=args.engine)
    print(summary.table())
    return 0
