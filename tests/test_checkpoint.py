"""Atomic checkpoints, keeping the last k, corrupt files, and resume to identical parameters."""

import numpy as np
import pytest

from piars.config import load_config
from piars.errors import CheckpointError
from piars.experiment.checkpoint import (
    atomic_write_text,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    save_checkpoint,
)
from piars.experiment.logger import read_metrics
from piars.experiment.runner import Runner


def test_atomic_write_leaves_no_temporary_files(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_only_the_last_checkpoints_are_kept(tmp_path):
    for it in range(1, 6):
        save_checkpoint(tmp_path, it, {"x": it}, "ars", keep=2)
    assert [it for it, _ in list_checkpoints(tmp_path)] == [4, 5]
    payload = load_checkpoint(list_checkpoints(tmp_path)[-1][1], "ars")
    assert payload["iteration"] == 5 and payload["state"] == {"x": 5}


def test_missing_corrupt_and_foreign_checkpoints_are_one_line_errors(tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint"):
        latest_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.pt")
    bad = tmp_path / "ckpt_00000001.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt") as info:
        load_checkpoint(bad)
    assert "\n" not in str(info.value)
    path = save_checkpoint(tmp_path, 2, {}, "sac")
    with pytest.raises(CheckpointError, match="algo='sac'"):
        load_checkpoint(path, "ars")


def _config(iterations):
    return load_config("halfcheetah_v2t", overrides=[
        "env.max_episode_steps=20", "ars.num_directions=4", "ars.top_directions=2",
        "ars.optimizer=adam", "eval.episodes=1", "eval.every=2", "ars.noise_table_size=20000",
        "backend.name=serial", "train.progress=false", "train.checkpoint_every=2",
        f"train.max_iterations={iterations}"])


def _interrupt_at(runner, iteration):
    """Ctrl-C when the rollouts of `iteration` are about to start."""
    search = runner.algorithm.search
    specs = search.training_specs

    def interrupted(it):
        if it == iteration:
            raise KeyboardInterrupt
        return specs(it)

    search.training_specs = interrupted


def test_interrupted_and_resumed_run_ends_with_the_same_parameters(tmp_path):
    with Runner(_config(5), tmp_path / "straight") as straight:
        straight.train()

    with Runner(_config(5), tmp_path / "split") as first, pytest.raises(KeyboardInterrupt):
        _interrupt_at(first, 4)
        first.train()
    assert first.iteration == 3
    with Runner(_config(5), tmp_path / "split") as second:
        assert second.resume() == 3  # the checkpoint written on the interruption
        summary = second.train(resumed=True)
    assert summary.iterations == 5
    a, b = second.algorithm.search, straight.algorithm.search
    assert np.array_equal(a.theta, b.theta)
    assert np.array_equal(a.normalizer.moments[""].m2, b.normalizer.moments[""].m2)
    assert a.optimizer.state_dict()["t"] == b.optimizer.state_dict()["t"] == 5
    rows = read_metrics(tmp_path / "split" / "metrics.csv")
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4, 5]
    ref = read_metrics(tmp_path / "straight" / "metrics.csv")
    assert [r["return_mean"] for r in rows] == [r["return_mean"] for r in ref]
    assert (tmp_path / "split" / "learning_curve.png").stat().st_size > 1000


def _state(iteration, replay_bytes=200_000):
    replay = {"obs": np.full(replay_bytes, iteration, np.uint8), "iteration": iteration}
    return {"counters": {"iteration": iteration},
            "algorithm": {"theta": np.full(3, float(iteration)), "replay": replay}}


def test_the_replay_buffer_is_one_file_beside_the_kept_checkpoints(tmp_path):
    for it in range(1, 6):
        save_checkpoint(tmp_path, it, _state(it), "piars", keep=3)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["ckpt_00000003.pt", "ckpt_00000004.pt", "ckpt_00000005.pt",
                     "replay_00000005.pt"]
    # the checkpoints hold no copy of the buffer
    assert all((tmp_path / n).stat().st_size < 20_000 for n in names if n.startswith("ckpt"))
    assert (tmp_path / "replay_00000005.pt").stat().st_size > 200_000
    latest = load_checkpoint(tmp_path / "ckpt_00000005.pt", "piars", side=True)
    replay = latest["state"]["algorithm"]["replay"]
    assert replay["iteration"] == 5 and np.all(replay["obs"] == 5)
    # without side=True (eval, export): the policy only, the buffer not read
    assert "replay" not in load_checkpoint(tmp_path / "ckpt_00000005.pt")["state"]["algorithm"]
    # an older checkpoint cannot be resumed: one line says why
    with pytest.raises(CheckpointError, match=r"replay buffer 'replay_00000004.pt' is missing "
                                              r".*there: replay_00000005.pt") as info:
        load_checkpoint(tmp_path / "ckpt_00000004.pt", "piars", side=True)
    assert "\n" not in str(info.value)
    np.testing.assert_array_equal(
        load_checkpoint(tmp_path / "ckpt_00000004.pt")["state"]["algorithm"]["theta"], [4.0] * 3)


def test_a_checkpoint_of_format_1_with_its_buffer_inside_still_loads(tmp_path):
    import io

    import torch

    buf = io.BytesIO()
    torch.save({"format": "piars-checkpoint/1", "algo": "piars", "iteration": 7,
                "state": _state(7, 10)}, buf)
    path = tmp_path / "ckpt_00000007.pt"
    path.write_bytes(buf.getvalue())
    payload = load_checkpoint(path, "piars", side=True)
    assert payload["state"]["algorithm"]["replay"]["iteration"] == 7


def test_checkpoints_get_the_umask_mode_like_the_other_files(tmp_path):
    import os
    import stat

    old = os.umask(0o022)
    try:
        save_checkpoint(tmp_path, 1, _state(1, 10), "piars")
        atomic_write_text(tmp_path / "config.yaml", "a: 1\n")
        (tmp_path / "plain.txt").write_text("x")
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()}
    assert modes == {"ckpt_00000001.pt": 0o644, "replay_00000001.pt": 0o644,
                     "config.yaml": 0o644, "plain.txt": 0o644}
