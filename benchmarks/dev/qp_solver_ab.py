"""The MPC's two QP solvers inside the environment: CPU per policy step and the walk they give.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/qp_solver_ab.py --rounds 2

Steps one task with action 0 from the same seeds, once with each solver per round, in one
process and alternating, so that the machine's load hits both alike. Prints per round and
solver the process CPU time per policy step and the mean distance walked, then per solver
    RESULT solver=<name> cpu_ms_per_policy_step=<median over rounds> mean_distance_m=<m>
and the ratio
    RATIO daqp_over_osqp=<CPU per step, median of the per-round ratios>
DAQP is exact where OSQP stops at its tolerance, so the walks agree closely but not bit for bit.
"""

from __future__ import annotations

import argparse
import statistics
import time

from piars.runtime.threads import limit_threads

limit_threads()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import piars.envs  # noqa: E402, F401  (registers the tasks)
from piars.envs.control.controller import ControllerConfig  # noqa: E402
from piars.envs.control.mpc import MPCParams  # noqa: E402
from piars.envs.control.qp_backends import QP_SOLVERS  # noqa: E402
from piars.envs.locomotion_env import LocomotionEnvConfig  # noqa: E402
from piars.envs.physics import ENGINES  # noqa: E402


def run(task: str, engine: str, solver: str, seeds: list[int], steps: int) -> tuple[float, float]:
    """CPU ms per policy step and mean distance over `seeds`, action 0, cameras on."""
    config = LocomotionEnvConfig(controller=ControllerConfig(mpc=MPCParams(qp_solver=solver)))
    env = gym.make(task, engine=engine, config=config)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    cpu_s, count, distances = 0.0, 0, []
    try:
        for seed in seeds:
            env.reset(seed=seed)
            start = time.process_time()
            info: dict = {}
            for _ in range(steps):
                _, _, terminated, truncated, info = env.step(action)
                count += 1
                if terminated or truncated:
                    break
            cpu_s += time.process_time() - start
            distances.append(float(info["distance_travelled_m"]))
    finally:
        env.close()
    return 1e3 * cpu_s / count, float(np.mean(distances))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="piars/UnevenSteppingStones-v0")
    parser.add_argument("--engine", default="mujoco", choices=ENGINES)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(10, 16)))
    parser.add_argument("--steps", type=int, default=200, help="policy steps per seed at most")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    for solver in QP_SOLVERS:  # warm-up: numba's compiled functions, the first setups
        run(args.task, args.engine, solver, args.seeds[:1], 20)
    cpu = {solver: [] for solver in QP_SOLVERS}
    distance = {}
    for round_index in range(args.rounds):
        for solver in ("osqp", "daqp"):
            ms, dist = run(args.task, args.engine, solver, args.seeds, args.steps)
            cpu[solver].append(ms)
            distance[solver] = dist
            print(f"round {round_index} {solver}: {ms:.2f} ms CPU per policy step, "
                  f"mean distance {dist:.3f} m", flush=True)
    for solver in QP_SOLVERS:
        print(f"RESULT solver={solver} cpu_ms_per_policy_step={statistics.median(cpu[solver]):.2f} "
              f"mean_distance_m={distance[solver]:.3f}")
    ratios = [d / o for d, o in zip(cpu["daqp"], cpu["osqp"], strict=True)]
    print(f"RATIO daqp_over_osqp={statistics.median(ratios):.3f}")


if __name__ == "__main__":
    main()
