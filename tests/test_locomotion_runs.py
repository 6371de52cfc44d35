"""PI-ARS on a MuJoCo locomotion task (uneven stepping stones, both cameras): Ray workers give
the serial run's result, also when an actor dies, and a resumed run repeats the uninterrupted
one exactly."""

import numpy as np
import pytest

from piars.config import load_config
from piars.experiment.runner import Runner
from piars.runtime.backends import RayBackend, make_backend

ITERATIONS = 2


def _config():
    return load_config("piars_quick", overrides=[
        "env.kwargs.engine=mujoco", "env.max_episode_steps=6", "ars.num_directions=2",
        "ars.top_directions=1", "pi.batch_size=8", "pi.k=2", "replay.capacity_steps=500",
        "eval.episodes=1", "eval.every=1", "train.progress=false", "backend.name=serial"])


def _train(make=None, run_dir=None, iterations=ITERATIONS, resume=False):
    runner = Runner(_config(), run_dir)
    search = runner.algorithm.search
    backend = None
    if make is not None:
        backend = search.backend = make(search.worker_spec)
    try:
        if resume:
            runner.resume()
        rows = [runner.iterate() for _ in range(iterations)]
        if run_dir is not None:
            runner.save_checkpoint()
        state = (search.theta.copy(), runner.algorithm.replay.state_dict())
    finally:
        runner.close()  # closes the backend too (the search owns it)
    return state, rows, backend


@pytest.fixture(scope="module")
def reference():
    return _train()


def _assert_same(a, b):
    (theta_a, replay_a), rows_a, _ = a
    (theta_b, replay_b), rows_b, _ = b
    np.testing.assert_array_equal(theta_a, theta_b)
    for key in ("depth_front", "proprio"):
        np.testing.assert_array_equal(replay_a["obs"][key], replay_b["obs"][key])
    for x, y in zip(rows_a, rows_b, strict=True):
        for key in ("return_mean", "eval_return_mean", "env_steps", "pi/infonce"):
            assert x[key] == y[key], key


def test_ray_workers_on_mujoco_stones_match_serial_even_when_an_actor_is_killed(reference):
    ray = pytest.importorskip("ray")
    import logging

    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.ERROR,
             log_to_driver=False)
    killed = []

    def kill_first(worker_index, actor):
        if not killed and worker_index == 0:
            killed.append(worker_index)
            ray.kill(actor)  # dies with its batch in flight

    try:
        run = _train(lambda spec: RayBackend(spec, 2, on_dispatch=kill_first))
    finally:
        ray.shutdown()
    assert killed and run[2].restarts >= 1
    _assert_same(reference, run)


def test_pool_workers_on_mujoco_stones_match_serial(reference):
    _assert_same(reference, _train(lambda spec: make_backend("pool", spec, 2)))


def test_resumed_mujoco_stones_run_repeats_the_uninterrupted_one(tmp_path):
    straight = _train(iterations=2 * ITERATIONS)
    _train(run_dir=tmp_path, iterations=ITERATIONS)
    (theta, replay), rows, _ = _train(run_dir=tmp_path, iterations=ITERATIONS, resume=True)
    np.testing.assert_array_equal(theta, straight[0][0])
    np.testing.assert_array_equal(replay["obs"]["proprio"], straight[0][1]["obs"]["proprio"])
    assert [r["eval_return_mean"] for r in rows] == [
        r["eval_return_mean"] for r in straight[1][ITERATIONS:]]
