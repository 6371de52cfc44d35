"""Scaling figures: throughput per worker count, the trainer's share, memory, a trial's cost.

Prints:
1. training episodes per second (inside `Backend.run`) with 1 and 2 pool workers and with 2 Ray
   workers on a two-node loopback cluster (`ray start --head` + `ray start --address`, one CPU
   each), HalfCheetah-v5 at horizon `--horizon`;
2. the trainer's share of iteration time (everything outside `Backend.run`: directions,
   broadcast, ranking, update, normaliser merge) at 16 and at 1024 directions, a fast
   environment (HalfCheetah-v5, horizon 10), 2 pool workers;
3. the memory of the perturbation mechanism at 600k parameters and 1024 directions: the noise
   table per process, the directions as sent (offsets), the peak extra memory of the gradient
   sum, against the 1024 x 600k matrix that explicit directions would need;
4. resident memory (VmRSS) over 1000 iterations of a fast environment (Pendulum-v1, horizon
   5, serial, with a run folder: metrics, TensorBoard, checkpoints), which must stay flat;
5. the measured cost of one piars/UnevenSteppingStones-v1 step, reset and full episode, and from
   it the core-hours of one iteration of `--directions` directions (and the workers that make
   its rollouts take a minute) and of one paper-scale trial (the paper's 2M-episode budget, and
   the upper bound 1024 directions x 2 signs x 4000 iterations), every episode at full length.

    OPENBLAS_NUM_THREADS=1 python benchmarks/scaling.py [--skip-cluster] [--iterations 3]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import statistics
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from piars.config import load_config
from piars.experiment.runner import Runner
from piars.runtime.backends import PoolBackend, RayBackend
from piars.runtime.noise import NoiseTable


def _rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _cheetah(horizon: int, directions: int) -> list[str]:
    return ["env.id=HalfCheetah-v5", f"env.max_episode_steps={horizon}", "policy.name=linear",
            "ars.variant=V2-t", f"ars.num_directions={directions}",
            f"ars.top_directions={max(1, directions // 2)}", "eval.episodes=0",
            "train.progress=false"]


def episodes_per_second(make_backend, overrides: list[str], iterations: int) -> float:
    with Runner(load_config(overrides=overrides)) as runner:
        search = runner.algorithm.search
        search.backend = make_backend(search.worker_spec)
        runner.iterate()  # warm-up: every worker loads MuJoCo and the first broadcast
        rows = [runner.iterate() for _ in range(iterations)]
    episodes = 2 * runner.cfg.ars.num_directions * iterations
    return episodes / sum(r["rollout_s"] for r in rows)


def throughput(args: argparse.Namespace) -> None:
    overrides = _cheetah(args.horizon, 16)
    print(f"1. training episodes per second, HalfCheetah-v5 horizon {args.horizon}, "
          f"16 directions (32 episodes per iteration), {args.iterations} timed iterations")
    for workers in (1, 2):
        eps = episodes_per_second(lambda spec, w=workers: PoolBackend(spec, w), overrides,
                                  args.iterations)
        print(f"   pool, {workers} worker(s):                 {eps:7.1f} episodes/s", flush=True)
    if args.skip_cluster:
        print("   two-node loopback Ray cluster:       skipped (--skip-cluster)")
        return
    import ray

    from piars.runtime.loopback_cluster import LoopbackCluster

    with LoopbackCluster(cpus_per_node=1) as cluster:
        cluster.start_head()
        cluster.add_node()
        eps = episodes_per_second(lambda spec: RayBackend(spec, 2, cluster.address), overrides,
                                  args.iterations)
        assert not ray.is_initialized()
    print(f"   Ray, 2 workers on 2 loopback nodes: {eps:7.1f} episodes/s", flush=True)


def trainer_share(args: argparse.Namespace) -> None:
    print("2. trainer's share of iteration time (outside Backend.run), HalfCheetah-v5 "
          "horizon 10, 2 pool workers, median of the timed iterations")
    for directions in (16, 1024):
        with Runner(load_config(overrides=_cheetah(10, directions))) as runner:
            search = runner.algorithm.search
            search.backend = PoolBackend(search.worker_spec, 2)
            runner.iterate()
            rows = [runner.iterate() for _ in range(args.iterations)]
        share = statistics.median(r["learner_s"] / r["iteration_s"] for r in rows)
        learner_ms = 1000 * statistics.median(r["learner_s"] for r in rows)
        iteration_s = statistics.median(r["iteration_s"] for r in rows)
        print(f"   {directions:5d} directions: trainer {100 * share:5.2f} % of {iteration_s:.3f} s "
              f"({learner_ms:.1f} ms per iteration)", flush=True)


def perturbation_memory() -> None:
    dim, directions, table_size = 600_000, 1024, 10_000_000
    print(f"3. perturbation memory at {dim} parameters, {directions} directions "
          f"(noise table of {table_size} float32, the default)")
    table = NoiseTable(table_size, seed=1)
    rng = np.random.default_rng(0)
    offsets = table.sample_offsets(rng, dim, directions)
    weights = rng.standard_normal(directions)
    gc.collect()
    tracemalloc.start()
    grad = table.weighted_sum(weights, offsets, dim)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    explicit = directions * dim * 4
    top = directions // 2  # the paper's top 512 of 1024: the directions one update sums
    seconds = []
    for _ in range(3):
        start = time.perf_counter()
        table.weighted_sum(weights[:top], offsets[:top], dim)
        seconds.append(time.perf_counter() - start)
    print(f"   noise table, once per process:      {table.noise.nbytes / 2**20:8.1f} MiB")
    print(f"   directions as sent (int64 offsets): {offsets.nbytes / 2**10:8.1f} KiB")
    print(f"   peak extra memory of the update:    {peak / 2**20:8.1f} MiB "
          f"(result {grad.nbytes / 2**20:.1f} MiB included)")
    print(f"   one perturbed theta in a worker:    {dim * 8 / 2**20:8.1f} MiB (float64)")
    print(f"   explicit 1024 x 600k float32:       {explicit / 2**20:8.1f} MiB")
    print(f"   the update's weighted sum, {top} x {dim // 1000}k: {min(seconds):8.2f} s "
          f"(fastest of 3; load average {os.getloadavg()[0]:.1f})", flush=True)


def _rss_over_iterations(iterations: int, run_dir: Path | None) -> tuple[list, float]:
    overrides = ["env.id=Pendulum-v1", "env.max_episode_steps=5", "policy.name=linear",
                 "ars.variant=V2-t", "ars.num_directions=4", "ars.top_directions=2",
                 "eval.every=10", "eval.episodes=1", "backend.name=serial",
                 f"train.max_iterations={iterations}",
                 f"train.checkpoint_every={max(1, iterations // 4)}",
                 "train.progress=false"]
    samples: list[tuple[int, float]] = []
    with Runner(load_config(overrides=overrides), run_dir) as runner:
        original = runner._log_row

        def log_row(row):
            original(row)
            if runner.iteration % max(1, iterations // 10) == 0:
                samples.append((runner.iteration, _rss_mib()))

        runner._log_row = log_row
        t0 = time.perf_counter()
        runner.train()
        wall = time.perf_counter() - t0
    return samples, wall


def resident_memory(iterations: int) -> None:
    print(f"4. resident memory (VmRSS, MiB) over {iterations} iterations, Pendulum-v1 horizon 5, "
          "4 directions, serial")
    with tempfile.TemporaryDirectory() as tmp:
        for label, run_dir in (("no run folder", None),
                               ("run folder (metrics, TensorBoard, checkpoints, plots)",
                                Path(tmp) / "run")):
            samples, wall = _rss_over_iterations(iterations, run_dir)
            line = ", ".join(f"{it}: {rss:.1f}" for it, rss in samples)
            # the first checkpoint also draws the learning curve, importing matplotlib once
            after = [(it, rss) for it, rss in samples if it > iterations // 4] or samples
            print(f"   {label}, by iteration: {line}")
            print(f"     growth {samples[0][0]} -> {samples[-1][0]}: "
                  f"{samples[-1][1] - samples[0][1]:+.1f} MiB; after the first checkpoint "
                  f"({after[0][0]} -> {after[-1][0]}): {after[-1][1] - after[0][1]:+.1f} MiB; "
                  f"{wall:.1f} s", flush=True)


# The paper's trial sizes in episodes (figure 5): its ~2M-episode budget, and the upper bound.
TRIAL_BUDGETS = (("the paper's budget of about 2M episodes per trial", 2_000_000),
                 ("upper bound: 1024 directions x 2 signs x 4000 iterations", 1024 * 2 * 4000))


def sizing_table(step_ms: float, reset_s: float, episode_steps: int, directions: int,
                 trials: int = 30) -> str:
    """docs/CLUSTER.md's sizing table (markdown) from figure 5's printed measurements: every
    figure of the guide's sizing is this arithmetic on the benchmark's output, so that the
    guide and a rerun cannot disagree (tests/test_docs_figures.py checks it)."""
    episode_s = reset_s + episode_steps * step_ms / 1000
    episodes = 2 * directions
    iteration_s = episodes * episode_s
    minute_workers = math.ceil(iteration_s / 60)
    per_worker = math.ceil(episodes / minute_workers) if minute_workers <= episodes else 1
    budget, upper = (n for _, n in TRIAL_BUDGETS)
    rows = [
        ("E, one full-length episode", f"{reset_s:.3f} s + {episode_steps} x {step_ms:.3f} ms",
         f"{episode_s:.2f} core-s"),
        ("one iteration's rollouts", f"{episodes} episodes x E",
         f"{iteration_s:,.0f} core-s = {iteration_s / 3600:.2f} core-hours"),
        ("rollout time of an iteration on W workers", f"{episodes} x E / W",
         f"{iteration_s / 3600:.2f} h / W"),
        ("workers for a one-minute iteration, by core-seconds", "ceil(2N x E / 60 s)",
         f"{minute_workers:,}"),
        ("the same in whole episodes (an episode runs on one worker)",
         f"ceil({episodes} / {minute_workers:,}) = {per_worker} episodes per worker",
         f"{per_worker} x E = {per_worker * episode_s:.0f} s per iteration"),
        ("one trial, the paper's 2M-episode budget", f"{budget:,} x E",
         f"{budget * episode_s / 3600:,.0f} core-hours ({math.ceil(budget / episodes)} "
         f"iterations)"),
        (f"the paper's {trials} trials", f"{trials} x {budget * episode_s / 3600:,.0f}",
         f"{trials * budget * episode_s / 3600:,.0f} core-hours"),
        ("upper bound, 4000 iterations", f"{upper:,} x E",
         f"{upper * episode_s / 3600:,.0f} core-hours"),
    ]
    lines = ["| quantity | arithmetic | value |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def trial_cost(steps: int, directions: int) -> None:
    import gymnasium as gym

    import piars  # noqa: F401

    env = gym.make("piars/UnevenSteppingStones-v1", disable_env_checker=True)
    base = env.unwrapped
    episode_steps = round(base.config.time_limit_s / base.config.policy_dt_s)
    rng = np.random.default_rng(0)
    # CPU time of this process (core-seconds, what a cluster bills), not wall time, which on a
    # shared machine also counts the time the process waited for a core; wall time is printed too
    t_reset = time.process_time()
    env.reset(seed=0)
    first_reset_s = time.process_time() - t_reset  # a fresh process: imports, compiled kernels
    t_reset = time.process_time()
    env.reset(seed=1)
    reset_s = time.process_time() - t_reset  # what every later episode of a worker pays
    timed = 0
    t0, wall0 = time.process_time(), time.perf_counter()
    while timed < steps:
        action = rng.uniform(-0.2, 0.2, env.action_space.shape)
        _, _, terminated, truncated, _ = env.step(action)
        timed += 1
        if terminated or truncated:
            t_r, wall_r = time.process_time(), time.perf_counter()
            env.reset(seed=timed)
            t0 += time.process_time() - t_r  # resets are counted once, below
            wall0 += time.perf_counter() - wall_r
    step_s = (time.process_time() - t0) / timed
    step_wall_s = (time.perf_counter() - wall0) / timed
    env.close()
    # every later figure is computed from the values as printed, so the docs can be checked
    step_ms, reset_s = round(1000 * step_s, 3), round(reset_s, 3)
    print(f"5. piars/UnevenSteppingStones-v1 ({base.engine}), CPU time: {step_ms:.3f} ms per "
          f"step ({timed} steps; wall {1000 * step_wall_s:.3f} ms), reset {reset_s:.3f} s "
          f"(first in the process {first_reset_s:.2f} s), {episode_steps} steps per full "
          f"episode, {directions} directions per iteration; sizing (every episode at full "
          f"length):")
    print(sizing_table(step_ms, reset_s, episode_steps, directions), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=3, help="timed iterations per point")
    parser.add_argument("--horizon", type=int, default=200, help="HalfCheetah horizon in 1.")
    parser.add_argument("--memory-iterations", type=int, default=1000)
    parser.add_argument("--stone-steps", type=int, default=40, help="timed steps in 5.")
    parser.add_argument("--directions", type=int, default=1024,
                        help="directions per iteration in 5. (piars_paper: 1024)")
    parser.add_argument("--skip-cluster", action="store_true")
    parser.add_argument("--only", type=int, nargs="*", help="run only these figures (1-5)")
    args = parser.parse_args()
    chosen = set(args.only or range(1, 6))
    # throughput figures mean little without the machine's load: print it with them
    load = Path("/proc/loadavg").read_text().split()[:3]
    print(f"machine: {os.cpu_count()} CPUs, load average {' '.join(load)}", flush=True)
    if 1 in chosen:
        throughput(args)
    if 2 in chosen:
        trainer_share(args)
    if 3 in chosen:
        perturbation_memory()
    if 4 in chosen:
        resident_memory(args.memory_iterations)
    if 5 in chosen:
        trial_cost(args.stone_steps, args.directions)


if __name__ == "__main__":
    main()
