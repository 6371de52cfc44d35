"""The bit-identity rule: both engines' trajectory digests are pinned (docs/CONTRIBUTING.md).

A speed change (a compiled kernel, a tighter loop, a refactor) must leave the environments'
behaviour unchanged to the last bit; this test fails when it does not. A change of behaviour on
purpose updates `PINNED` in the same commit, saying why, with the line this prints:

    OPENBLAS_CORETYPE=Haswell OPENBLAS_NUM_THREADS=1 python -m piars.envs.digest \\
        --episodes 2 --steps 20 --engine ENGINE

It runs in a child process with OpenBLAS's Haswell kernels (fused multiply-add; any x86-64
CPU with AVX2), because the BLAS kernels OpenBLAS would pick on an older CPU round differently.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from piars.envs.physics import ENGINES

EPISODES, STEPS = 2, 20
# engine -> (digest, policy steps): two episodes of at most 20 steps on each paper task (-v0).
PINNED = {
    "mujoco": ("36afdb5d56f0eb38bebe9ea51a43c8c297fca698efecea795a8d73ff785d1acc", 160),
    "pybullet": ("610c107994b39080d7a1ae68e1860ed151133a25187a6b7b6a8dde85125af98a", 160),
}


def _digest(engine: str) -> tuple[str, int]:
    env = dict(os.environ, OPENBLAS_CORETYPE="Haswell", OPENBLAS_NUM_THREADS="1",
               OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-m", "piars.envs.digest", "--engine", engine,
         "--episodes", str(EPISODES), "--steps", str(STEPS)],
        env=env, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    found = re.search(r"^RESULT digest=([0-9a-f]{64}) steps=(\d+) engine=(\w+)$", done.stdout,
                      re.MULTILINE)
    assert found and found.group(3) == engine, done.stdout
    return found.group(1), int(found.group(2))


def test_every_engine_has_a_pinned_digest():
    assert set(PINNED) == set(ENGINES)


@pytest.mark.parametrize("engine", ENGINES)
def test_the_trajectory_digest_is_the_pinned_one(engine):
    digest, steps = _digest(engine)
    assert (digest, steps) == PINNED[engine], (
        f"{engine}: the environments' behaviour changed (digest {digest[:8]}, {steps} steps; "
        f"pinned {PINNED[engine][0][:8]}, {PINNED[engine][1]} steps). If no change was meant, "
        "find the one that rounds differently; if it was meant, update PINNED (see the module "
        "docstring) and say why in the commit.")
