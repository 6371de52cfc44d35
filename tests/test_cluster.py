"""A real two-node Ray cluster on loopback: `piars train --ray-address` uses both nodes.

The head and the second node are started with the ``ray`` CLI (own port, own temp folder,
one CPU and a custom resource each); training joins with ``--ray-address``. Which node ran
each batch is read from the pids the backend dispatched to: Ray workers are child processes of
their node's raylet. Both nodes are stopped at the end, also when the test fails.
"""

from __future__ import annotations

import numpy as np
import pytest

from piars import cli
from piars.config import load_config
from piars.experiment.checkpoint import latest_checkpoint, load_checkpoint
from piars.experiment.runner import Runner
from piars.runtime import backends
from piars.runtime.loopback_cluster import RAY_CLI, LoopbackCluster

pytestmark = pytest.mark.skipif(RAY_CLI is None, reason="the `ray` command-line tool is missing")

OVERRIDES = [
    "algo=ars", "env.id=Pendulum-v1", "env.max_episode_steps=40", "policy.name=linear",
    "ars.variant=V2-t", "ars.num_directions=6", "ars.top_directions=3",
    "ars.noise_table_size=20000", "eval.every=2", "eval.episodes=2",
    "train.max_iterations=3", "train.checkpoint_every=1", "train.progress=false",
]


@pytest.fixture(scope="module")
def cluster():
    c = LoopbackCluster(cpus_per_node=1)
    try:
        c.start_head()
        c.add_node()
        yield c
    finally:
        c.stop()
    assert not c.alive_pids(), "processes of the test cluster survived"


def _serial_theta() -> np.ndarray:
    cfg = load_config(overrides=OVERRIDES + ["backend.name=serial"])
    with Runner(cfg) as runner:
        runner.train()
        return runner.algorithm.theta


def test_training_joins_the_cluster_and_uses_both_nodes(cluster, tmp_path, monkeypatch):
    import ray

    assert not ray.is_initialized()
    dispatched: list[int] = []  # pid of the actor each batch went to
    node_of: dict[int, int] = {}  # actor pid -> node index, read while the actors live
    original_init = backends.RayBackend.__init__

    def recording_init(self, spec, workers, address=None, on_dispatch=None):
        original_init(self, spec, workers, address,
                      on_dispatch=lambda w, actor: dispatched.append(self.pids[w]))
        # both nodes announced themselves with their own custom resource
        resources = ray.cluster_resources()
        assert resources.get("piars_node0") == 1 and resources.get("piars_node1") == 1
        assert resources.get("CPU") == 2
        for index in (0, 1):
            node_of.update(dict.fromkeys(cluster.node_pids(index) & set(self.pids), index))

    monkeypatch.setattr(backends.RayBackend, "__init__", recording_init)
    run_dir = tmp_path / "run"
    code = cli.main(["train", *OVERRIDES, "--backend", "ray", "--ray-address", cluster.address,
                     "--run-dir", str(run_dir), "--no-progress"])
    assert code == 0
    assert not ray.is_initialized()  # the trainer disconnected from the cluster

    used = set(dispatched)
    assert len(used) == 2 and used <= set(node_of), "an actor ran outside the two nodes"
    assert sorted(node_of[pid] for pid in used) == [0, 1], "batches did not go to both nodes"

    # what ran on the cluster is what runs serially, to the bit
    state = load_checkpoint(latest_checkpoint(run_dir), "ars")["state"]
    assert state["counters"]["iteration"] == 3
    assert np.array_equal(state["algorithm"]["theta"], _serial_theta())
