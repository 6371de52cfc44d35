"""numba kernels: a one-line notice while they compile, and a cache that every later process
loads them from."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numba

from piars.envs import kernels

WORKLOAD = """
import json, sys
from piars.envs import kernels
kernels.install_notice()
kernels.run_workload(["piars/FlatGround-v0", "piars/UnevenSteppingStones-v0"],
                     ["mujoco", "pybullet"], steps=3)
compiled, loaded = kernels.compile_counts()
print(json.dumps({"compiled": compiled, "loaded": loaded, "cold": kernels.cache_is_cold()}))
"""


def _run(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600, check=True, env={**os.environ, **(env or {})})


def test_a_compiling_piars_kernel_is_announced_once_in_one_line(capsys, monkeypatch):
    monkeypatch.setattr(kernels, "_announced", False)
    kernels.install_notice()
    kernels.install_notice()  # idempotent: one listener

    def twice(x):
        return 2 * x

    def thrice(x):
        return 3 * x

    def elsewhere(x):
        return 4 * x

    twice.__module__ = thrice.__module__ = "piars.fake_kernels"
    capsys.readouterr()
    numba.njit(elsewhere)(1)  # not a piars kernel: nothing said
    assert capsys.readouterr().err == ""
    numba.njit(twice)(1)
    numba.njit(thrice)(1)
    assert capsys.readouterr().err == kernels.NOTICE + "\n"


def test_every_kernel_is_cached_so_a_later_process_compiles_nothing():
    _run(WORKLOAD)  # compiles whatever the cache lacks (nothing, on a warm checkout)
    second = _run(WORKLOAD)
    counts = json.loads(second.stdout.strip().splitlines()[-1])
    assert counts["compiled"] == 0 and counts["loaded"] > 20 and not counts["cold"]
    assert kernels.NOTICE not in second.stderr


def test_an_empty_cache_is_seen_as_cold(tmp_path):
    code = "from piars.envs import kernels; print(kernels.cache_is_cold())"
    assert _run(code, {"NUMBA_CACHE_DIR": str(tmp_path)}).stdout.strip() == "True"
