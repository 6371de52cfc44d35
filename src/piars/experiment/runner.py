"""The one training loop: budgets, counters, timing, evaluation, logging, checkpoints, resume.

`Runner` drives any algorithm object (`piars.algos.interface.Algorithm`): it runs iterations
until a budget in ``train`` is spent (iterations, training episodes, wall time, or a target
evaluation return), evaluates the unperturbed policy every ``eval.every`` iterations on
``eval.episodes`` seeded episodes, writes the run folder (``config.yaml``, ``metrics.csv`` and
TensorBoard, ``checkpoints/ckpt_*.pt`` every ``train.checkpoint_every`` iterations, the learning
curve), and turns SIGTERM into the same orderly stop as Ctrl-C: the last complete iteration is
saved. A checkpoint holds the counters and the algorithm's `state_dict`, so a resumed run
repeats exactly what an uninterrupted one does.
"""

from __future__ import annotations

import errno
import math
import shutil
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from piars.algorithm_registry import ignored_sections
from piars.algos.interface import Algorithm, Counters
from piars.algos.registry import make_algorithm
from piars.config import Config, dump_config
from piars.envs.kernels import cache_is_cold, run_workload
from piars.envs.physics import DEFAULT_ENGINE
from piars.experiment.checkpoint import (
    atomic_write_text,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    save_checkpoint,
)
from piars.experiment.logger import RunLogger, read_metrics
from piars.experiment.plots import plot_learning_curve
from piars.experiment.progress import Budget, Progress
from piars.experiment.run_folder import initial_network
from piars.extras import MissingExtraError, installed, missing_message
from piars.runtime.backends import Backend
from piars.runtime.noise import STREAM_EVAL, derive_seed
from piars.runtime.rollout import success_rate

# Fields that may change when a run is resumed: budgets and where it runs, nothing that
# changes what an iteration computes.
RESUMABLE_PREFIXES = ("train.", "backend.")

# a full disk, a full quota, a file-size limit: the run stops with one line, exit code 1
DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)

# What `Runner.train` writes before its first iteration: a run that failed then leaves these only.
START_FILES = ("config.yaml", "metrics.csv", "tensorboard", "checkpoints")


def failed_start(run_dir: Path) -> bool:
    """Whether `run_dir` holds only what a run that stopped before its first iteration left
    (its config, a metrics.csv without rows, no checkpoint): nothing a new start would lose."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return False
    names = {p.name for p in run_dir.iterdir()}
    if not names or not names <= set(START_FILES):
        return False
    if list_checkpoints(run_dir / "checkpoints") or read_metrics(run_dir / "metrics.csv"):
        return False
    checkpoints = run_dir / "checkpoints"
    return not checkpoints.exists() or (checkpoints.is_dir() and not any(
        not p.name.startswith(".") for p in checkpoints.iterdir()))  # (".tmp": a cut write)


def clear_failed_start(run_dir: Path) -> None:
    """Empty a `failed_start` folder, so the new start's TensorBoard holds its events only."""
    for name in START_FILES:
        path = Path(run_dir) / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


def warm_kernels(cfg: Config) -> None:
    """Compile the simulator's kernels here, once, before rollout processes start, when the
    cache lacks them (each process would otherwise compile its own copy at its first reset)."""
    if not cfg.env.id.startswith("piars/") or "backend" in ignored_sections(cfg.algo):
        return
    if cfg.backend.name == "serial" or cfg.backend.workers == 1 or not cache_is_cold():
        return
    engine = cfg.env.kwargs.get("engine", DEFAULT_ENGINE)
    run_workload([cfg.env.id], [engine], steps=2)


def preflight(cfg: Config, resume: bool = False) -> None:
    """What can fail after the run folder is written, checked before it is: the network a
    fresh start begins from (``init_from``), the backend's package (the Ray backend starts
    with the first rollouts)."""
    if cfg.init_from is not None and not resume:
        initial_network(cfg.init_from, cfg.algo)
    if "backend" in ignored_sections(cfg.algo):
        return  # (SAC steps its one environment in this process)
    if cfg.backend.name == "ray" and not installed("ray"):
        raise MissingExtraError(missing_message("backend.name=ray (--backend ray)", "ray", "ray"))


@dataclass(frozen=True)
class EvalStats:
    """One evaluation of the unperturbed policy: NaN success rate or distance where the env
    reports none."""

    return_mean: float
    return_std: float
    steps: int
    success_rate: float  # course crossed, goal reached
    distance_mean_m: float  # info["distance_travelled_m"] at the end of the episodes


@dataclass
class TrainSummary:
    iterations: int
    episodes: int
    env_steps: int
    wall_s: float
    last_eval_return: float
    reached_target_at_episodes: int | None
    stopped_by: str


class Runner:
    """Trains ``algorithm`` (default: the one ``config.algo`` names) under ``config.train``."""

    def __init__(self, config: Config, run_dir: Path | str | None = None,
                 backend: Backend | None = None, algorithm: Algorithm | None = None) -> None:
        self.cfg = config
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.algorithm = algorithm if algorithm is not None else make_algorithm(config, backend)
        self.iteration = 0
        self.episodes = 0
        self.env_steps = 0
        self.wall_s = 0.0
        self.last_eval_return = math.nan
        self.reached_target_at: int | None = None
        self.logger: RunLogger | None = None
        # False from the start of an iteration until its row is logged: a checkpoint written
        # then would mix two iterations
        self._consistent = True
        # init_from is read at the first iteration of a fresh start (a resume has its own)
        self._started = False

    # ------------------------------------------------------------ budgets

    def budget(self) -> Budget:
        t = self.cfg.train
        return Budget(t.max_iterations, t.max_episodes, t.max_wall_s,
                      self.algorithm.episodes_per_iteration())

    def stop_reason(self) -> str | None:
        """Why the run stops before the next iteration, or None to go on."""
        t = self.cfg.train
        if t.max_iterations is not None and self.iteration >= t.max_iterations:
            return "max_iterations"
        # stop before an iteration that would overrun the episode budget
        if t.max_episodes is not None and \
                self.episodes + max(self.algorithm.episodes_per_iteration(), 1) > t.max_episodes:
            return "max_episodes"
        if t.max_wall_s is not None and self.wall_s >= t.max_wall_s:
            return "max_wall_s"
        if self.reached_target_at is not None:
            return "target_eval_return"
        return None

    # ------------------------------------------------------------ evaluation

    def evaluation_seeds(self, iteration: int) -> list[int]:
        """The environment seeds of the evaluation at `iteration` (the same every time with
        ``eval.fixed_episodes``)."""
        e = self.cfg.eval
        seed = self.cfg.seed if e.seed is None else e.seed
        if e.fixed_episodes:
            return [derive_seed(seed, STREAM_EVAL, k) for k in range(e.episodes)]
        return [derive_seed(seed, STREAM_EVAL, iteration, k) for k in range(e.episodes)]

    def evaluate(self, iteration: int) -> EvalStats:
        """The unperturbed policy on the seeds of `iteration`."""
        episodes = self.algorithm.evaluate(self.evaluation_seeds(iteration))
        returns = np.array([e.episode_return for e in episodes])
        distances = [e.distance_m for e in episodes if e.distance_m is not None]
        return EvalStats(float(returns.mean()), float(returns.std()),
                         sum(e.steps for e in episodes),
                         success_rate([e.success for e in episodes]),
                         float(np.mean(distances)) if distances else math.nan)

    def _evaluate_if_due(self, iteration: int, row: dict[str, float]) -> float:
        """Every ``eval.every`` iterations: evaluate, add it to `row`, note a reached target.

        Returns the seconds spent (0 when no evaluation was due).
        """
        if not (self.cfg.eval.episodes > 0 and iteration % self.cfg.eval.every == 0):
            return 0.0
        start = time.perf_counter()
        stats = self.evaluate(iteration)
        mean = stats.return_mean
        self.last_eval_return = mean
        row["eval_return_mean"], row["eval_return_std"] = mean, stats.return_std
        row["eval_success_rate"] = stats.success_rate  # course crossed / goal reached
        row["eval_distance_mean_m"] = stats.distance_mean_m
        target = self.cfg.train.target_eval_return
        if target is not None and self.reached_target_at is None and mean >= target:
            self.reached_target_at = self.episodes
        return time.perf_counter() - start

    # ------------------------------------------------------------ one iteration

    def start(self) -> None:
        """Before the first iteration of a fresh start: take ``init_from``'s network."""
        if self._started:
            return
        self._started = True
        if self.cfg.init_from is None or self.iteration > 0:
            return
        network = initial_network(self.cfg.init_from, self.cfg.algo)
        self.algorithm.start_from(network)
        trained_on = ("" if network["env_id"] == self.cfg.env.id
                      else f"; it was trained on {network['env_id']}, this run on "
                           f"{self.cfg.env.id}")
        print(f"starting from the network of {network['checkpoint']} ({network['algo']}, "
              f"iteration {network['iteration']}){trained_on}", file=sys.stderr)

    def iterate(self) -> dict[str, float]:
        """One training iteration and, when due, an evaluation; returns its metrics row."""
        self.start()
        t0 = time.perf_counter()
        it = self.iteration + 1
        counters = Counters(it, self.episodes, self.env_steps)
        collected = self.algorithm.collect(counters)
        t1 = time.perf_counter()
        self._consistent = False  # from here the state moves to iteration `it`
        result = self.algorithm.update(counters, collected)
        t2 = time.perf_counter()
        self.iteration = it
        self.episodes += result.episodes
        self.env_steps += result.env_steps
        row: dict[str, float] = {"episodes": self.episodes, "env_steps": self.env_steps,
                                 **result.metrics}
        eval_s = self._evaluate_if_due(it, row)
        elapsed = time.perf_counter() - t0
        self.wall_s += elapsed
        rollout_s = t1 - t0
        row.update({"wall_s": self.wall_s, "iteration_s": elapsed, "rollout_s": rollout_s,
                    "learner_s": t2 - t1,
                    "steps_per_s": result.env_steps / rollout_s if rollout_s > 0 else math.nan,
                    **result.timings, "eval_s": eval_s})
        return row

    def _log_row(self, row: dict[str, float]) -> None:
        if self.logger is not None:
            self.logger.log(self.iteration, row)
        self._consistent = True

    def _evaluate_initial_policy(self) -> None:
        """The row of iteration 0 (``eval.at_start``): the evaluation of the initial policy."""
        row: dict[str, float] = {"episodes": float(self.episodes),
                                 "env_steps": float(self.env_steps)}
        row["eval_s"] = self._evaluate_if_due(0, row)
        row["wall_s"] = self.wall_s
        self._log_row(row)

    # ------------------------------------------------------------ run folder

    def state_dict(self) -> dict[str, Any]:
        return {"counters": {"iteration": self.iteration, "episodes": self.episodes,
                             "env_steps": self.env_steps, "wall_s": self.wall_s,
                             "last_eval_return": self.last_eval_return,
                             "reached_target_at": self.reached_target_at},
                "algorithm": self.algorithm.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        c = state["counters"]
        self.iteration = int(c["iteration"])
        self.episodes = int(c["episodes"])
        self.env_steps = int(c["env_steps"])
        self.wall_s = float(c["wall_s"])
        self.last_eval_return = float(c["last_eval_return"])
        self.reached_target_at = c["reached_target_at"]
        self.algorithm.load_state_dict(state["algorithm"])

    def save_checkpoint(self) -> Path | None:
        if self.run_dir is None:
            return None
        return save_checkpoint(self.run_dir / "checkpoints", self.iteration, self.state_dict(),
                               self.cfg.algo, self.cfg.train.keep_checkpoints)

    def resume(self) -> int:
        """Load the latest checkpoint of `run_dir`; returns its iteration."""
        if self.run_dir is None:
            raise ValueError("resume needs a run folder")
        payload = load_checkpoint(latest_checkpoint(self.run_dir), self.cfg.algo, side=True)
        self.load_state_dict(payload["state"])
        self._started = True  # the checkpoint holds the network init_from once gave
        return self.iteration

    def _save_and_plot(self) -> None:
        self.save_checkpoint()
        title = f"{self.algorithm.label} on {self.cfg.env.id} (seed {self.cfg.seed})"
        plot_learning_curve(self.run_dir / "metrics.csv", self.run_dir / "learning_curve.png",
                            title, self.algorithm.curve_labels)

    # ------------------------------------------------------------ the loop

    def train(self, resumed: bool = False) -> TrainSummary:
        """Iterate until a budget in ``train`` is spent; writes the run folder if there is one."""
        t = self.cfg.train
        if self.run_dir is not None:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            atomic_write_text(self.run_dir / "config.yaml", dump_config(self.cfg))
            self.logger = RunLogger(self.run_dir, self.iteration if resumed else None)
        progress = Progress(self.budget(), self.iteration, t.progress,
                            desc=f"{self.cfg.algo} {self.cfg.env.id}")
        previous = signal.getsignal(signal.SIGTERM)
        if previous is signal.SIG_DFL:
            # a terminated run saves its last complete iteration, like Ctrl-C
            signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
        try:
            if not resumed:
                self.start()
            if (not resumed and self.iteration == 0 and self.cfg.eval.at_start
                    and self.cfg.eval.episodes > 0):
                self._evaluate_initial_policy()
            while (reason := self.stop_reason()) is None:
                row = self.iterate()
                self._log_row(row)
                progress.update(row, self.iteration, self.episodes, self.wall_s)
                if self.run_dir is not None and self.iteration % t.checkpoint_every == 0:
                    self._save_and_plot()
            stopped_by = reason
        finally:
            if previous is signal.SIG_DFL:
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
            progress.close()
            if self.run_dir is not None and self.iteration > 0 and self._consistent:
                self._save_and_plot()
            if self.logger is not None:
                self.logger.close()
        return TrainSummary(self.iteration, self.episodes, self.env_steps, self.wall_s,
                            self.last_eval_return, self.reached_target_at, stopped_by)

    def close(self) -> None:
        """Release the algorithm's environments and backend."""
        self.algorithm.close()

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _raise_keyboard_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def train_run_folder(cfg: Config, run_dir: Path, resume: bool) -> int:
    """Train (or resume) the run in `run_dir`, reporting on the terminal; the exit code
    (0 done, 130 interrupted, 1 disk full). A folder that a failed start left (`failed_start`)
    is started again, whether resumed or not."""
    preflight(cfg, resume)
    warm_kernels(cfg)
    if failed_start(run_dir):
        print(f"{run_dir} holds a run that stopped before its first iteration: starting it "
              f"again", file=sys.stderr)
        clear_failed_start(run_dir)
        resume = False
    with Runner(cfg, run_dir) as runner:
        if resume:
            start = runner.resume()
            print(f"resuming {run_dir} from iteration {start}", file=sys.stderr)
        try:
            summary = runner.train(resumed=resume)
        except KeyboardInterrupt:
            print(f"interrupted at iteration {runner.iteration}; resume with: "
                  f"piars train --resume {run_dir}", file=sys.stderr)
            return 130
        except OSError as exc:
            if exc.errno not in DISK_FULL_ERRNOS:
                raise
            # checkpoints are written atomically, so the last one on disk is whole
            found = list_checkpoints(run_dir / "checkpoints")
            last = f"iteration {found[-1][0]}" if found else "none"
            print(f"piars: error: no space left on device writing the run folder "
                  f"{str(run_dir)!r} ({exc.strerror}); last checkpoint: {last}; resume with: "
                  f"piars train --resume {run_dir}", file=sys.stderr)
            return 1
    target = ("" if summary.reached_target_at_episodes is None
              else f" target reached at {summary.reached_target_at_episodes} episodes;")
    print(f"run folder: {run_dir}; {summary.iterations} iterations, {summary.episodes} episodes, "
          f"{summary.env_steps} env steps, {summary.wall_s:.0f} s; last eval return "
          f"{summary.last_eval_return:.1f};{target} stopped by {summary.stopped_by}")
    return 0
