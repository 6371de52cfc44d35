"""A/B of the MuJoCo environment step's CPU time between two source trees, in lockstep.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/tick_ab.py --base BASE_TREE/src --new NEW_TREE/src
    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/tick_ab.py --base B/src --new N/src --blocks 6 \
        --pairs 60 --segment-steps 20

Two child processes, one with ``PYTHONPATH=BASE`` and one with ``PYTHONPATH=NEW``, each make
`piars/UnevenSteppingStones-v0` on MuJoCo (both cameras) and step the same stream of rollouts:
episodes from seeds 0, 1, 2, ... with a seeded stream of random actions, reset (untimed) when an
episode ends. They run on one core (``--cpu``) and take turns: the parent asks one child for
``--segment-steps`` policy steps, then the other for the same steps of its own copy of the
stream, the order swapped every pair. Where the two trees compute the same trajectories (the
same `benchmarks/dev/trajectory_digest.py` line), the two halves of a pair did the same simulation
work a fraction of a second apart, so a change in the host's speed (on these machines the same
code takes 4-8 ms per step from one ten-second stretch to the next) hits both alike. A process
also has a speed of its own (memory layout: an A/A run of one pair of processes gave 0.976), so
the run is ``--blocks`` such pairs of fresh processes, one after the other, each stepping the
stream from its start. Prints per block its median ratio and at the end
    RATIO new_over_base=<median of all per-pair ratios> low=<x> high=<x> pairs=<n>
    CPU base_ms_per_step=<x> new_ms_per_step=<x>
with ``low``/``high`` the 2.5 and 97.5 percentiles of that median over bootstrap resamples of
the blocks and of the pairs within them. Below 1 means the new tree is faster. Python's and
numba's caches go to a temporary folder per tree, so nothing is written into either tree.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

TASK = "piars/UnevenSteppingStones-v0"

CHILD = r"""
import sys, time
from piars.runtime.threads import limit_threads
limit_threads()
import gymnasium as gym
import numpy as np
import piars.envs  # noqa: F401  (registers the tasks)
env = gym.make(sys.argv[1], engine="mujoco")
env.reset(seed=1000)
for _ in range(20):  # warm-up: compiled kernels loaded, first-call costs paid
    env.step(np.zeros(env.action_space.shape, dtype=np.float32))
episode = 0
def start(seed):
    env.reset(seed=seed)
    return np.random.default_rng(seed)
rng = start(episode)
print("READY", flush=True)
for line in sys.stdin:
    steps = int(line)
    if steps <= 0:
        break
    cpu_s = 0.0
    for _ in range(steps):
        action = rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32)
        t0 = time.process_time()
        *_, terminated, truncated, _info = env.step(action)
        cpu_s += time.process_time() - t0
        if terminated or truncated:
            episode += 1
            rng = start(episode)
    print(f"CPU {cpu_s!r}", flush=True)
"""


class Child:
    """One tree's environment in its own process, stepping on request."""

    def __init__(self, src: str, cache_root: Path, label: str, cpu: int | None) -> None:
        env = dict(os.environ)
        env["PYTHONPATH"] = src
        env["OPENBLAS_NUM_THREADS"] = "1"
        env["PYTHONPYCACHEPREFIX"] = str(cache_root / label / "py")
        env["NUMBA_CACHE_DIR"] = str(cache_root / label / "numba")
        self.label = label
        self.proc = subprocess.Popen([sys.executable, "-c", CHILD, TASK], env=env, text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        if cpu is not None:  # both children on one core: neither side gets the quieter one
            os.sched_setaffinity(self.proc.pid, {cpu})
        self._expect("READY")

    def _expect(self, word: str) -> str:
        line = self.proc.stdout.readline()
        if not line.startswith(word):
            self.proc.kill()
            raise RuntimeError(f"the {self.label} child stopped (exit {self.proc.wait()}); "
                               f"its error is above")
        return line

    def step(self, steps: int) -> float:
        self.proc.stdin.write(f"{steps}\n")
        self.proc.stdin.flush()
        return float(self._expect("CPU").split()[1])

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.write("0\n")
            self.proc.stdin.flush()
            self.proc.wait()


def bootstrap_median_interval(blocks: list[np.ndarray], seed: int = 0, draws: int = 2000
                              ) -> tuple[float, float]:
    """2.5 and 97.5 percentiles of the median ratio over resamples of the blocks (with
    replacement) and of the pairs within each: a process's own speed (memory layout) varies by
    a percent or two from one start to the next, so the blocks, not the pairs, are the units."""
    rng = np.random.default_rng(seed)
    medians = np.empty(draws)
    for k in range(draws):
        picked = rng.integers(len(blocks), size=len(blocks))
        medians[k] = np.median(np.concatenate(
            [rng.choice(blocks[b], size=blocks[b].size) for b in picked]))
    return float(np.percentile(medians, 2.5)), float(np.percentile(medians, 97.5))


def run_block(args, cache_root: Path, cpu: int | None, block: int
              ) -> tuple[list[float], list[float]]:
    """One pair of fresh children (the one started first alternates per block) and
    ``args.pairs`` segment pairs; returns the CPU seconds of each side's segments."""
    order = [("base", args.base), ("new", args.new)]
    if block % 2:
        order.reverse()
    children = {label: Child(src, cache_root, label, cpu) for label, src in order}
    base, new = children["base"], children["new"]
    base_s, new_s = [], []
    try:
        for pair in range(args.pairs):
            if pair % 2 == 0:
                b = base.step(args.segment_steps)
                n = new.step(args.segment_steps)
            else:
                n = new.step(args.segment_steps)
                b = base.step(args.segment_steps)
            base_s.append(b)
            new_s.append(n)
    finally:
        for child in children.values():
            child.close()
    return base_s, new_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="source tree A (the folder holding piars/)")
    parser.add_argument("--new", required=True, help="source tree B")
    parser.add_argument("--blocks", type=int, default=6,
                        help="pairs of fresh child processes, one after the other")
    parser.add_argument("--pairs", type=int, default=60, help="segment pairs per block")
    parser.add_argument("--segment-steps", type=int, default=20,
                        help="policy steps per segment (one side of a pair)")
    parser.add_argument("--cpu", type=int, default=max(os.sched_getaffinity(0)),
                        help="the core both children run on (-1: leave them to the scheduler)")
    args = parser.parse_args()
    if args.blocks < 1 or args.pairs < 1 or args.segment_steps < 1:
        parser.error("--blocks, --pairs and --segment-steps must be >= 1")
    cache_root = Path(tempfile.gettempdir()) / "piars_tick_ab"
    cpu = None if args.cpu < 0 else args.cpu
    blocks, base_total, new_total = [], 0.0, 0.0
    for block in range(args.blocks):
        base_s, new_s = run_block(args, cache_root, cpu, block)
        ratios = np.array(new_s) / np.array(base_s)
        blocks.append(ratios)
        base_total += sum(base_s)
        new_total += sum(new_s)
        print(f"block {block}: median ratio {statistics.median(ratios):.4f}, base "
              f"{1e3 * sum(base_s) / (len(base_s) * args.segment_steps):.3f} ms/step",
              flush=True)
    low, high = bootstrap_median_interval(blocks)
    steps = args.blocks * args.pairs * args.segment_steps
    print(f"RATIO new_over_base={np.median(np.concatenate(blocks)):.4f} low={low:.4f} "
          f"high={high:.4f} pairs={args.blocks * args.pairs}")
    print(f"CPU base_ms_per_step={1e3 * base_total / steps:.4f} "
          f"new_ms_per_step={1e3 * new_total / steps:.4f}")


if __name__ == "__main__":
    main()
