"""The simulator's numba kernels: a one-line notice while they compile, and compiling them all.

Every kernel is ``numba.njit(cache=True)``: the first process after installing (or changing)
piars compiles them, for tens of seconds, and writes them to numba's cache, from which every
later process loads them in a fraction of a second. `install_notice` says so in one line on
stderr when a compilation actually starts (numba's "numba:compile" event fires on a cache miss
only), so a first ``reset()`` is never a silent wait. ``python -m piars.envs.kernels`` compiles
every kernel of every task on both engines where a wait is expected (``make`` runs it after
installing), and `cache_is_cold` lets a launcher compile them once before it starts rollout
processes, instead of each process compiling its own copy.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Iterator, Sequence

import gymnasium as gym
import numpy as np
from numba.core import event
from numba.core.registry import CPUDispatcher

NOTICE = ("piars: compiling the simulator's numba kernels (once after installing or updating "
          "piars; later processes load them from numba's cache)")

# Kernels called from Python on every step of every task (their callees are compiled into
# them): while any of them is missing from the cache, the next environment compiles.
SENTINEL_KERNELS = (
    "piars.envs.control.controller:_swing_inputs",
    "piars.envs.control.mpc:_condensed_qp",
    "piars.envs.control.gait:_update_legs",
    "piars.envs.robot.laikago:_sense",
    "piars.envs.robot.kinematics:_all_legs",
)

_lock = threading.Lock()
_installed = False
_announced = False


class _CompileNotice(event.Listener):
    def on_start(self, ev: event.Event) -> None:
        global _announced
        dispatcher = (ev.data or {}).get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if not module.startswith("piars."):
            return
        with _lock:
            if _announced:
                return
            _announced = True
        print(NOTICE, file=sys.stderr, flush=True)

    def on_end(self, ev: event.Event) -> None:
        pass


def install_notice() -> None:
    """Print `NOTICE` once in this process when a piars kernel starts compiling."""
    global _installed
    with _lock:
        if _installed:
            return
        _installed = True
    event.register("numba:compile", _CompileNotice())


def _dispatcher(path: str) -> CPUDispatcher:
    module_name, _, name = path.partition(":")
    module = __import__(module_name, fromlist=[name])
    return getattr(module, name)


def _cached(dispatcher: CPUDispatcher) -> bool:
    try:
        # a fresh index (source unchanged since it was written) lists the cached overloads
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # a numba without this layout: assume cached, say nothing wrong
        return True


def cache_is_cold() -> bool:
    """Whether the next environment would compile kernels (a sentinel is not cached)."""
    return not all(_cached(_dispatcher(path)) for path in SENTINEL_KERNELS)


def piars_dispatchers() -> Iterator[CPUDispatcher]:
    """The numba kernels of the piars modules imported so far."""
    for name, module in sorted(sys.modules.items()):
        if not name.startswith("piars.") or module is None:
            continue
        for obj in vars(module).values():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == name:
                yield obj


def compile_counts() -> tuple[int, int]:
    """(compilations, loads from the cache) of the piars kernels in this process so far."""
    misses = hits = 0
    for dispatcher in piars_dispatchers():
        misses += sum(dispatcher.stats.cache_misses.values())
        hits += sum(dispatcher.stats.cache_hits.values())
    return misses, hits


def run_workload(tasks: Sequence[str], engines: Sequence[str], steps: int = 5) -> None:
    """Reset each task on each engine and take a few seeded random steps: every code path
    that compiles a kernel (cameras, terrains, controller, both engines) runs once."""
    rng = np.random.default_rng(0)
    for engine in engines:
        for task in tasks:
            env = gym.make(task, engine=engine, disable_env_checker=True)
            try:
                env.reset(seed=0)
                for _ in range(steps):
                    action = rng.uniform(-0.5, 0.5, env.action_space.shape).astype(np.float32)
                    _, _, terminated, truncated, _ = env.step(action)
                    if terminated or truncated:
                        break
            finally:
                env.close()


def piars_tasks() -> list[str]:
    import piars.envs  # noqa: F401  (registers the ids; light: entry points are strings)

    return sorted(k for k in gym.registry if k.startswith("piars/"))


def main(argv: Sequence[str] | None = None) -> int:
    # Here, not at the top: locomotion_env imports this module for install_notice, and the
    # physics package it would load is only needed by the command line.
    from piars.envs.physics import ENGINES

    parser = argparse.ArgumentParser(description="Compile every piars kernel into numba's "
                                                 "cache (every task, both engines).")
    parser.add_argument("--engines", nargs="+", choices=ENGINES, default=list(ENGINES))
    parser.add_argument("--tasks", nargs="+", default=None, help="default: every piars task")
    args = parser.parse_args(argv)
    install_notice()
    start = time.perf_counter()
    run_workload(args.tasks or piars_tasks(), args.engines)
    compiled, loaded = compile_counts()
    print(f"piars kernels: {compiled} compiled into numba's cache, {loaded} loaded from it, "
          f"in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
