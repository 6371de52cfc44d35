"""A digest of fixed rollouts, to check that a speed change leaves the behaviour unchanged.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dev/trajectory_digest.py [--engine pybullet]
    PYTHONPATH=OTHER_CHECKOUT/src OPENBLAS_NUM_THREADS=1 python benchmarks/dev/trajectory_digest.py

Prints ``RESULT digest=<sha256> steps=<n> engine=<name>``: the same line on both sides of a
change when, and only when, the environments agree to the last bit on these rollouts (two
episodes of at most 120 steps on each paper task; `piars.envs.digest` says what is hashed).
On this code, with FMA BLAS kernels (docs/CONTRIBUTING.md), MuJoCo gives 73e8b65c... (734
steps) and PyBullet dc8db806... (804 steps); `tests/test_trajectory_digest.py` pins a shorter
run of the same function.
"""

from __future__ import annotations

from piars.runtime.threads import limit_threads

limit_threads()

from piars.envs.digest import main  # noqa: E402

if __name__ == "__main__":
    main()
