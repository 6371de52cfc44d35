"""Fault injection: what goes wrong in a long run must not change its result or its files.

- a rollout worker killed with SIGKILL mid-iteration (pool process; Ray actor on a cluster);
- a whole Ray worker node lost mid-iteration (training goes on with the node that is left);
- the trainer process killed with SIGKILL, then ``piars train --resume``;
- a process killed inside a checkpoint write (temp file written, not yet renamed);
- a corrupt, truncated, foreign or other-algorithm checkpoint;
- a full disk while logging.

Each compares the final parameters with an undisturbed serial run of the same config, to the
bit. The full disk is simulated in-process (documented at `full_disk`): every file opened under
the run folder gets writes that stop half-way with ENOSPC once the disk "fills".
"""

from __future__ import annotations

import errno
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from piars import cli
from piars.config import load_config
from piars.experiment.checkpoint import (
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    save_checkpoint,
)
from piars.experiment.logger import read_metrics
from piars.experiment.runner import Runner
from piars.runtime.backends import PoolBackend, RayBackend
from piars.runtime.loopback_cluster import RAY_CLI, LoopbackCluster

OVERRIDES = [
    "algo=ars", "env.id=Pendulum-v1", "env.max_episode_steps=40", "policy.name=linear",
    "ars.variant=V2-t", "ars.num_directions=6", "ars.top_directions=3",
    "ars.noise_table_size=20000", "eval.every=2", "eval.episodes=2",
    "train.checkpoint_every=1", "train.progress=false", "backend.name=serial",
]
REPO = Path(__file__).resolve().parents[1]


def _config(iterations: int, *extra: str):
    return load_config(overrides=OVERRIDES + [f"train.max_iterations={iterations}", *extra])


_REFERENCE: dict[int, np.ndarray] = {}


def reference_theta(iterations: int) -> np.ndarray:
    """Theta after `iterations` undisturbed serial iterations (cached per test session)."""
    if iterations not in _REFERENCE:
        with Runner(_config(iterations)) as runner:
            runner.train()
            _REFERENCE[iterations] = runner.algorithm.theta.copy()
    return _REFERENCE[iterations]


def _final_theta(run_dir: Path) -> np.ndarray:
    return load_checkpoint(latest_checkpoint(run_dir), "ars")["state"]["algorithm"]["theta"]


def _run_cli(*argv: str) -> tuple[int, list[str]]:
    proc = subprocess.run([sys.executable, "-m", "piars.cli", *argv], capture_output=True,
                          text=True, timeout=180, cwd=REPO,
                          env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    return proc.returncode, proc.stderr.strip().splitlines()


# ------------------------------------------------------------ rollout workers


def test_sigkill_of_a_pool_worker_mid_iteration_changes_nothing():
    iterations = 3
    killed: list[int] = []
    dispatches = [0]

    def kill_in_iteration_two(worker_index: int, pid: int) -> None:
        dispatches[0] += 1
        # 2 workers x 4 batches each: the 10th dispatch is in iteration 2, others still busy
        if dispatches[0] == 10 and not killed:
            killed.append(pid)
            os.kill(pid, signal.SIGKILL)

    runner = Runner(_config(iterations))
    search = runner.algorithm.search
    search.backend = backend = PoolBackend(search.worker_spec, 2,
                                           on_dispatch=kill_in_iteration_two)
    try:
        runner.train()
        assert killed and backend.restarts == 1
        assert killed[0] not in [w.pid for w in backend.workers]
    finally:
        runner.close()
    assert runner.iteration == iterations
    assert np.array_equal(runner.algorithm.theta, reference_theta(iterations))


@pytest.fixture(scope="module")
def cluster():
    if RAY_CLI is None:
        pytest.skip("the `ray` command-line tool is missing")
    c = LoopbackCluster(cpus_per_node=1)
    try:
        c.start_head()
        c.add_node()
        yield c
    finally:
        c.stop()
    assert not c.alive_pids(), "processes of the test cluster survived"


def _train_on_cluster(cluster: LoopbackCluster, iterations: int, on_dispatch) -> Runner:
    runner = Runner(_config(iterations))
    search = runner.algorithm.search
    search.backend = RayBackend(search.worker_spec, 2, cluster.address, on_dispatch=on_dispatch)
    try:
        runner.train()
    finally:
        runner.close()
    return runner


def test_sigkill_of_a_ray_actor_process_mid_iteration_changes_nothing(cluster):
    killed: list[int] = []
    count = [0]

    def kill(worker_index: int, actor) -> None:
        count[0] += 1
        backend = actor_owner[0]
        if count[0] == 10 and not killed:
            killed.append(backend.pids[worker_index])
            os.kill(backend.pids[worker_index], signal.SIGKILL)  # the process, not ray.kill

    actor_owner: list[RayBackend] = []
    original = RayBackend.__init__

    def init(self, *args, **kwargs):
        actor_owner.append(self)
        original(self, *args, **kwargs)

    RayBackend.__init__ = init
    try:
        trainer = _train_on_cluster(cluster, 3, kill)
    finally:
        RayBackend.__init__ = original
    assert killed and actor_owner[0].restarts == 1
    assert np.array_equal(trainer.algorithm.theta, reference_theta(3))


def test_loss_of_a_worker_node_mid_iteration_goes_on_with_what_is_left(cluster):
    # must run after the other cluster tests of this module: it takes node 1 away for good
    lost: list[int] = []
    backends: list[RayBackend] = []
    original = RayBackend.__init__

    def init(self, *args, **kwargs):
        backends.append(self)
        original(self, *args, **kwargs)

    count = [0]

    def kill_node(worker_index: int, actor) -> None:
        count[0] += 1
        backend = backends[0]
        if count[0] >= 10 and not lost and backend.pids[worker_index] in cluster.node_pids(1):
            # in iteration 2, right after a batch went to the node-1 actor: it is in flight
            lost.append(worker_index)
            cluster.kill_node(1)

    RayBackend.__init__ = init
    try:
        trainer = _train_on_cluster(cluster, 4, kill_node)
    finally:
        RayBackend.__init__ = original
    assert lost
    assert not cluster.node_pids(1)
    # its replacement waits for a CPU that no node has any more; one worker did the rest
    assert backends[0].live_workers == 1 and backends[0].starting
    assert trainer.iteration == 4
    assert np.array_equal(trainer.algorithm.theta, reference_theta(4))


# ------------------------------------------------------------ the trainer process


def test_sigkill_of_the_trainer_then_resume_gives_the_uninterrupted_result(tmp_path):
    iterations = 40
    run_dir = tmp_path / "run"
    args = [f"{o}" for o in OVERRIDES] + [f"train.max_iterations={iterations}",
                                          "train.checkpoint_every=5"]
    proc = subprocess.Popen([sys.executable, "-m", "piars.cli", "train", *args, "--run-dir",
                             str(run_dir)], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL,
                            env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    try:
        deadline = time.monotonic() + 120
        while not list_checkpoints(run_dir / "checkpoints") and time.monotonic() < deadline:
            assert proc.poll() is None, "the trainer ended before its first checkpoint"
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)  # no handler runs: nothing is saved on the way out
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
    done = list_checkpoints(run_dir / "checkpoints")[-1][0]
    assert 5 <= done < iterations

    assert cli.main(["train", "--resume", str(run_dir), "--no-progress"]) == 0
    assert np.array_equal(_final_theta(run_dir), reference_theta(iterations))
    rows = read_metrics(run_dir / "metrics.csv")
    assert [int(r["iteration"]) for r in rows] == list(range(1, iterations + 1))


_WRITER = """
import os, sys, time
import numpy as np
from piars.experiment import checkpoint

def stalled_fsync(fd):
    print("inside the write", flush=True)  # temp file written, rename still to come
    time.sleep(120)

checkpoint.os.fsync = stalled_fsync
state = {"theta": np.ones(1_000_000)}
checkpoint.save_checkpoint(sys.argv[1], 999, state, "ars")
"""


def test_kill_during_a_checkpoint_write_keeps_the_previous_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    assert cli.main(["train", *OVERRIDES, "train.max_iterations=2", "--run-dir", str(run_dir),
                     "--no-progress"]) == 0
    ckpt_dir = run_dir / "checkpoints"
    before = list_checkpoints(ckpt_dir)
    assert [i for i, _ in before] == [1, 2]

    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(ckpt_dir)], cwd=REPO,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "inside the write"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
    # the half-done write left only its temp file, which is not taken for a checkpoint
    leftovers = [p.name for p in ckpt_dir.iterdir() if p.name.endswith(".tmp")]
    assert len(leftovers) == 1 and leftovers[0].startswith(".ckpt_00000999.pt.")
    assert list_checkpoints(ckpt_dir) == before
    assert latest_checkpoint(run_dir) == before[-1][1]
    assert load_checkpoint(before[-1][1], "ars")["iteration"] == 2

    # and the run resumes from it to the uninterrupted result
    assert cli.main(["train", "--resume", str(run_dir), "train.max_iterations=4",
                     "--no-progress"]) == 0
    assert np.array_equal(_final_theta(run_dir), reference_theta(4))


# ------------------------------------------------------------ bad checkpoints


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    assert cli.main(["train", *OVERRIDES, "train.max_iterations=2", "--run-dir", str(run_dir),
                     "--no-progress"]) == 0
    return run_dir


def _spoil(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "garbage":
        path.write_bytes(b"this is not a checkpoint\n" * 10)
    elif how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "foreign":
        torch.save({"model": {"w": torch.zeros(3)}, "epoch": 7}, path)
    elif how == "other-algo":
        payload = torch.load(path, weights_only=False)
        payload["algo"] = "sac"
        torch.save(payload, path)


@pytest.mark.parametrize(("how", "message"), [
    ("garbage", "checkpoint '{path}' is corrupt (cannot be read)"),
    ("truncated", "checkpoint '{path}' is corrupt (cannot be read)"),
    ("empty", "checkpoint '{path}' is corrupt (cannot be read)"),
    ("foreign", "checkpoint '{path}' is not a piars checkpoint "
                "(allowed formats: piars-checkpoint/2, piars-checkpoint/1)"),
    ("other-algo", "checkpoint '{path}' was written by algo='sac', not algo='ars'"),
])
def test_a_bad_checkpoint_gives_one_clear_line(finished_run, tmp_path, capsys, how, message):
    import shutil

    run_dir = tmp_path / "copy"
    shutil.copytree(finished_run, run_dir)
    latest = latest_checkpoint(run_dir)
    _spoil(latest, how)
    capsys.readouterr()
    code = cli.main(["train", "--resume", str(run_dir), "train.max_iterations=3",
                     "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err == [f"piars: error: {message.format(path=latest)}"]


def test_the_real_cli_reports_a_corrupt_checkpoint_with_exit_2(finished_run, tmp_path):
    import shutil

    run_dir = tmp_path / "copy"
    shutil.copytree(finished_run, run_dir)
    latest = latest_checkpoint(run_dir)
    _spoil(latest, "truncated")
    code, err = _run_cli("train", "--resume", str(run_dir), "--no-progress")
    assert code == 2
    assert err == [f"piars: error: checkpoint '{latest}' is corrupt (cannot be read)"]


# ------------------------------------------------------------ a full disk


class _FullDisk:
    """Files opened under `root` stop taking bytes once `full` is set (ENOSPC half-way).

    Simulation: `io.open` (which `open`, `Path.open` and `os.fdopen` all call) is wrapped, so
    every write of this process under `root` fails the way a full file system fails: part of
    the buffer lands, then OSError(ENOSPC). Reading, renaming and deleting still work.
    """

    def __init__(self, root: Path) -> None:
        self.root = str(root.resolve())
        self.full = False
        self.failures = 0
        self._open = io.open

    def _under_root(self, file: object) -> bool:
        if isinstance(file, int):
            try:
                file = os.readlink(f"/proc/self/fd/{file}")
            except OSError:
                return False
        try:
            return os.path.abspath(os.fspath(file)).startswith(self.root)
        except TypeError:
            return False

    def open(self, file, mode="r", *args, **kwargs):
        handle = self._open(file, mode, *args, **kwargs)
        if not any(c in mode for c in "wax+") or not self._under_root(file):
            return handle
        disk = self

        class Handle:
            def __getattr__(self, name):
                return getattr(handle, name)

            def write(self, data):
                if disk.full:
                    disk.failures += 1
                    handle.write(data[: len(data) // 2])
                    handle.flush()
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                return handle.write(data)

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                handle.close()

            def __iter__(self):
                return iter(handle)

        return Handle()


@pytest.fixture
def full_disk(tmp_path, monkeypatch):
    disk = _FullDisk(tmp_path)
    monkeypatch.setattr(io, "open", disk.open)
    return disk


def test_a_full_disk_gives_a_clear_error_and_no_corrupt_checkpoint(tmp_path, full_disk,
                                                                   capsys, monkeypatch):
    run_dir = tmp_path / "run"
    original_iterate = Runner.iterate

    def iterate(self):
        row = original_iterate(self)
        if self.iteration == 3:
            full_disk.full = True  # the disk fills while iteration 3 is being logged
        return row

    monkeypatch.setattr(Runner, "iterate", iterate)
    code = cli.main(["train", *OVERRIDES, "train.max_iterations=5", "--run-dir", str(run_dir),
                     "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert full_disk.failures >= 1
    assert code == 1
    assert len(err) == 1
    assert err[0].startswith(f"piars: error: no space left on device writing the run folder "
                             f"{str(run_dir)!r}")
    assert err[0].endswith(f"last checkpoint: iteration 2; resume with: piars train --resume "
                           f"{run_dir}")
    # every checkpoint on disk is whole, and there are no temp files left behind
    ckpts = list_checkpoints(run_dir / "checkpoints")
    assert [i for i, _ in ckpts] == [1, 2]
    for _, path in ckpts:
        load_checkpoint(path, "ars")
    assert not [p for p in (run_dir / "checkpoints").iterdir() if p.name.endswith(".tmp")]

    # once there is room again, the run resumes to the undisturbed result
    full_disk.full = False
    monkeypatch.setattr(Runner, "iterate", original_iterate)
    assert cli.main(["train", "--resume", str(run_dir), "--no-progress"]) == 0
    assert np.array_equal(_final_theta(run_dir), reference_theta(5))
    rows = read_metrics(run_dir / "metrics.csv")
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4, 5]


def test_save_checkpoint_on_a_full_disk_leaves_the_folder_as_it_was(tmp_path, full_disk):
    directory = tmp_path / "checkpoints"
    save_checkpoint(directory, 1, {"theta": np.zeros(10)}, "ars")
    before = sorted(p.name for p in directory.iterdir())
    full_disk.full = True
    with pytest.raises(OSError) as info:
        save_checkpoint(directory, 2, {"theta": np.ones(100_000)}, "ars")
    assert info.value.errno == errno.ENOSPC
    assert sorted(p.name for p in directory.iterdir()) == before
    full_disk.full = False
    assert load_checkpoint(latest_checkpoint(tmp_path), "ars")["iteration"] == 1
