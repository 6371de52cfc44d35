"""A Ray cluster of real nodes on this machine: to try `--ray-address` without a cluster.

`LoopbackCluster` runs ``ray start --head`` and ``ray start --address=...`` as separate
processes, exactly as on a cluster, each node with its own CPUs and a custom resource
(``piars_node<k>``) so that placement can be checked. Everything it starts lives under its own
``--temp-dir`` and ports, and `stop` kills only those processes (found through /proc), never
other Ray instances on the machine (``ray stop`` would kill every one of them). The cluster
tests, the fault tests and `benchmarks/scaling.py` run on it.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RAY_CLI = shutil.which("ray", path=str(Path(sys.executable).parent)) or shutil.which("ray")


def _read_proc(pid: int) -> tuple[int, str] | None:
    """(parent pid, command line) of a live process, or None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(
            errors="replace")
    except (OSError, ValueError):
        return None
    # the command name in stat may hold spaces and parentheses: split after the last ")"
    fields = stat[stat.rfind(")") + 2:].split()
    return int(fields[1]), cmdline


def _process_table() -> dict[int, tuple[int, str]]:
    table = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            info = _read_proc(int(entry))
            if info is not None:
                table[int(entry)] = info
    return table


def _with_descendants(roots: set[int], table: dict[int, tuple[int, str]]) -> set[int]:
    found = set(roots)
    grew = True
    while grew:
        grew = False
        for pid, (ppid, _) in table.items():
            if ppid in found and pid not in found:
                found.add(pid)
                grew = True
    return found


def _kill(pids: set[int], grace_s: float = 2.0) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in pids:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline and any(_alive(p) for p in pids):
            time.sleep(0.05)


def _alive(pid: int) -> bool:
    info = _read_proc(pid)
    if info is None:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


class LoopbackCluster:
    """A head node and worker nodes started with the ``ray`` CLI on 127.0.0.1."""

    def __init__(self, cpus_per_node: int = 1) -> None:
        if RAY_CLI is None:
            raise RuntimeError("the ray command-line tool is not installed")
        self.cpus_per_node = cpus_per_node
        # socket paths must stay under 108 bytes: a short folder directly in /tmp
        self.temp_dir = Path(tempfile.mkdtemp(prefix="piray", dir="/tmp"))
        rng = random.Random(os.getpid() ^ time.time_ns())
        self.port = rng.randrange(20000, 40000)
        self._ports = iter(rng.sample(range(40000, 60000), 64))
        self.address = f"127.0.0.1:{self.port}"
        self.nodes: list[set[int]] = []  # top-level pids each `ray start` left running
        self.env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", OPENBLAS_NUM_THREADS="1",
                        OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")

    def _ours(self, table: dict[int, tuple[int, str]]) -> set[int]:
        # never this process or its parents, whose command lines may name the folder too
        mine, pid = set(), os.getpid()
        while pid in table and pid not in mine:
            mine.add(pid)
            pid = table[pid][0]
        return {pid for pid, (_, cmd) in table.items()
                if str(self.temp_dir) in cmd and pid not in mine}

    def _start(self, args: list[str]) -> None:
        before = self._ours(_process_table())
        cmd = [RAY_CLI, "start", "--node-ip-address=127.0.0.1", f"--num-cpus={self.cpus_per_node}",
               f"--resources={{\"piars_node{len(self.nodes)}\": 1}}",
               f"--temp-dir={self.temp_dir}", "--disable-usage-stats",
               f"--dashboard-agent-listen-port={next(self._ports)}",
               f"--dashboard-agent-grpc-port={next(self._ports)}",
               f"--runtime-env-agent-port={next(self._ports)}",
               f"--metrics-export-port={next(self._ports)}", *args]
        proc = subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=180)
        started = self._ours(_process_table()) - before
        self.nodes.append(started)
        if proc.returncode != 0:
            raise RuntimeError(f"`{' '.join(cmd)}` failed:\n{proc.stdout}\n{proc.stderr}")

    def start_head(self) -> LoopbackCluster:
        self._start(["--head", f"--port={self.port}", "--include-dashboard=false",
                     f"--dashboard-port={next(self._ports)}",
                     f"--ray-client-server-port={next(self._ports)}"])
        return self

    def add_node(self) -> int:
        """Start one more worker node; returns its index (its resource is piars_node<index>)."""
        self._start([f"--address={self.address}"])
        return len(self.nodes) - 1

    def node_pids(self, index: int) -> set[int]:
        """Every live process of node `index` (its raylet, agents and Ray workers)."""
        return {p for p in _with_descendants(self.nodes[index], _process_table()) if _alive(p)}

    def kill_node(self, index: int) -> None:
        """SIGKILL a whole node, as when a machine drops off the network."""
        _kill(self.node_pids(index), grace_s=0.0)

    def stop(self) -> None:
        """Stop every process of this cluster (and only those) and delete its temp folder."""
        _kill(self.alive_pids())
        shutil.rmtree(self.temp_dir, ignore_errors=True)

    def alive_pids(self) -> set[int]:
        """Every live process of this cluster."""
        table = _process_table()
        roots = self._ours(table).union(*self.nodes)
        return {p for p in _with_descendants(roots, table) if _alive(p) and p != os.getpid()}

    def __enter__(self) -> LoopbackCluster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
