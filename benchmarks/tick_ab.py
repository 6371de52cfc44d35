"""A/B of the MuJoCo environment step's CPU time between two source trees, in one run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/tick_ab.py --base BASE_TREE/src --new NEW_TREE/src
    OPENBLAS_NUM_THREADS=1 python benchmarks/tick_ab.py --base B/src --new N/src --rounds 4 \
        --seeds 0 1 2 --steps 200

Each round runs one child process with ``PYTHONPATH=BASE`` and then one with ``PYTHONPATH=NEW``
(alternating, so that a change in the machine's load hits both alike). A child makes
`piars/UnevenSteppingStones-v0` on MuJoCo (both cameras), runs a short warm-up episode (numba's
cache, first-call costs), then for each seed resets and steps up to ``--steps`` policy steps with
a seeded stream of random actions, and reports its process CPU time per policy step (resets not
counted). Per round it prints the two figures and their ratio, at the end the line
    RATIO new_over_base=<median of the per-round ratios>
Below 1 means the new tree is faster. Python's and numba's caches go to a temporary folder per
tree, so nothing is written into either source tree.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

TASK = "piars/UnevenSteppingStones-v0"

CHILD = r"""
import sys, time
from piars.runtime.threads import limit_threads
limit_threads()
import gymnasium as gym
import numpy as np
import piars.envs  # noqa: F401  (registers the tasks)
task, steps, seeds = sys.argv[1], int(sys.argv[2]), [int(s) for s in sys.argv[3:]]
env = gym.make(task, engine="mujoco")
env.reset(seed=1000)
for _ in range(20):  # warm-up: compiled kernels loaded, first-call costs paid
    env.step(np.zeros(env.action_space.shape, dtype=np.float32))
cpu_s = 0.0
n = 0
for seed in seeds:
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        action = rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32)
        t0 = time.process_time()
        *_, terminated, truncated, _info = env.step(action)
        cpu_s += time.process_time() - t0
        n += 1
        if terminated or truncated:
            break
print(f"CHILD cpu_ms_per_step={1e3 * cpu_s / n:.4f} steps={n}")
"""


def run_child(src: str, cache_root: Path, label: str, steps: int, seeds: list[int]) -> float:
    env = dict(os.environ)
    env["PYTHONPATH"] = src
    env["OPENBLAS_NUM_THREADS"] = "1"
    env["PYTHONPYCACHEPREFIX"] = str(cache_root / label / "py")
    env["NUMBA_CACHE_DIR"] = str(cache_root / label / "numba")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, TASK, str(steps), *map(str, seeds)],
        env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"child for {src} failed:\n{out.stderr[-3000:]}")
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("CHILD "))
    return float(line.split("cpu_ms_per_step=")[1].split()[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="source tree A (the folder holding piars/)")
    parser.add_argument("--new", required=True, help="source tree B")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--steps", type=int, default=200, help="policy steps per seed at most")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    cache_root = Path(tempfile.gettempdir()) / "piars_tick_ab"
    # One untimed child per tree first: it fills that tree's numba cache.
    for label, src in (("base", args.base), ("new", args.new)):
        run_child(src, cache_root, label, 1, args.seeds[:1])
    ratios = []
    for r in range(args.rounds):
        base_ms = run_child(args.base, cache_root, "base", args.steps, args.seeds)
        new_ms = run_child(args.new, cache_root, "new", args.steps, args.seeds)
        ratios.append(new_ms / base_ms)
        print(f"round {r}: base_cpu_ms_per_step={base_ms:.3f} new_cpu_ms_per_step={new_ms:.3f} "
              f"ratio={ratios[-1]:.3f}", flush=True)
    print(f"RATIO new_over_base={statistics.median(ratios):.3f}")


if __name__ == "__main__":
    main()
