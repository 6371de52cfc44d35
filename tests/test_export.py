"""piars export: the TorchScript file reproduces the training-time policy on raw robot frames
(run through the one depth pipeline, process_depth, on the robot side).

A tiny PI-ARS run (one iteration on the easy stepping stones) gives a real run folder; the
simulator, seen as a robot with 640x480 depth cameras, records a short log driven by the
training-time policy; the log is replayed through the exported file.
"""

import numpy as np
import pytest
import torch

from piars.cli import main
from piars.config import load_config
from piars.deploy import (
    ControlLoop,
    ExportedPolicy,
    LogRecorder,
    ReplayRobot,
    SimRobot,
    TrainingTimePolicy,
)
from piars.envs.depth import DepthRange, process_depth
from piars.errors import ConfigError
from piars.experiment.export import export_policy, load_exported
from piars.experiment.run_folder import load_trained_policy
from piars.experiment.runner import Runner

ENV_ID = "piars/EasySteppingStones-v1"


def make_run(run_dir, env_id=ENV_ID):
    # the preset's PyTorch initialisation: every layer random, so the images move the command
    cfg = load_config("piars_tiny", overrides=["seed=3", f"env.id={env_id}"])
    with Runner(cfg, run_dir) as runner:
        runner.train()
    return run_dir


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("export") / "run")


@pytest.fixture(scope="module")
def recorded(run_dir, tmp_path_factory):
    """A 4-step log of raw 640x480 frames, driven by the training-time policy."""
    trained = load_trained_policy(run_dir)
    robot = SimRobot(ENV_ID, seed=5, env_kwargs={"time_limit_s": 1.0})
    recorder = LogRecorder(robot.policy_dt_s)
    with robot:
        stats = ControlLoop(robot, TrainingTimePolicy(trained), realtime=False,
                            on_step=recorder).run(max_steps=4)
    assert stats.steps == 4
    return recorder.save(tmp_path_factory.mktemp("log") / "log.npz"), trained


def test_recorded_frames_are_full_size_and_have_holes(recorded):
    log = ReplayRobot(recorded[0]).log
    assert log["depth_front_m"].shape == (4, 480, 640)
    assert log["depth_rear_m"].shape == (4, 480, 640)
    # the sensor-noise model drops pixels, so the in-painting is exercised
    assert (log["depth_front_m"] == 0).mean() > 0.001
    assert (log["depth_rear_m"] == 0).mean() > 0.001


def test_export_matches_training_policy_on_recorded_frames(recorded, run_dir, tmp_path):
    path, trained = recorded
    out = tmp_path / "policy.pt"
    assert main(["export", str(run_dir), "--out", str(out)]) == 0
    replay = ReplayRobot(path)
    stats = ControlLoop(replay, ExportedPolicy(out), realtime=False).run()
    assert stats.steps == 4 and stats.stopped_by == "log_end"
    sent, recorded_commands = replay.sent_commands, replay.recorded_commands
    assert np.abs(sent - recorded_commands).max() <= 1e-5
    # the commands are not constant, so the match is not trivial
    assert np.abs(np.diff(recorded_commands, axis=0)).max() > 1e-2
    # and the depth images matter: other frames give another command
    module, _ = load_exported(out)
    front = torch.from_numpy(process_depth(replay.log["depth_front_m"][0], DepthRange(0.2, 3.0)))
    rear = torch.from_numpy(process_depth(replay.log["depth_rear_m"][0], DepthRange(0.25, 3.0)))
    proprio = torch.from_numpy(replay.log["proprio"][0])
    a = module(front, rear, proprio).numpy()
    b = module(front.flip(0), rear, proprio).numpy()
    assert np.abs(a - recorded_commands[0]).max() <= 1e-5
    assert np.abs(a - b).max() > 1e-4


def test_export_metadata_and_default_path(run_dir):
    result = export_policy(run_dir)
    assert result["torchscript"] == run_dir / "export" / "policy.pt"
    _, meta = load_exported(result["torchscript"])
    assert meta["env_id"] == ENV_ID
    assert meta["cameras"]["depth_front"]["near_m"] == pytest.approx(0.2)
    assert meta["cameras"]["depth_rear"]["near_m"] == pytest.approx(0.25)
    assert len(meta["action_names"]) == 20 and meta["policy_dt_s"] == pytest.approx(0.05)


def test_export_errors(tmp_path, capsys):
    assert main(["export", str(tmp_path / "nope")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    with pytest.raises(ConfigError):
        load_exported(tmp_path / "missing.pt")


def test_export_of_a_frame_stack_policy_matches_on_odd_sized_frames(tmp_path):
    """Moving platforms: 3-frame stacks kept by the runtime; 80x60 frames (2.5x down-sampling)."""
    run_dir = make_run(tmp_path / "run", env_id="piars/MovingPlatforms-v1")
    trained = load_trained_policy(run_dir)
    assert trained.observation_space["depth_front"].shape == (3, 24, 32)
    robot = SimRobot("piars/MovingPlatforms-v1", seed=6, raw_size_px=(80, 60),
                     env_kwargs={"time_limit_s": 1.0})
    recorder = LogRecorder(robot.policy_dt_s)
    with robot:
        ControlLoop(robot, TrainingTimePolicy(trained), realtime=False,
                    on_step=recorder).run(max_steps=4)
    out = export_policy(run_dir, tmp_path / "stack.pt")["torchscript"]
    replay = ReplayRobot(recorder.arrays())
    policy = ExportedPolicy(out)
    ControlLoop(replay, policy, realtime=False).run()
    assert np.abs(replay.sent_commands - replay.recorded_commands).max() <= 1e-5
    # a second run starts a fresh stack (the loop resets the policy), so it repeats the first
    first = replay.sent_commands.copy()
    ControlLoop(replay, policy, realtime=False).run()
    np.testing.assert_array_equal(replay.sent_commands, first)


def test_export_onnx_without_the_onnx_package_fails_naming_the_extra_and_writes_nothing(
        run_dir, tmp_path, capsys, monkeypatch):
    import piars.experiment.export as export

    monkeypatch.setattr(export, "installed", lambda module: module != "onnx")
    out = tmp_path / "policy.pt"
    assert main(["export", str(run_dir), "--onnx", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'piars[onnx]'" in err[0]
    assert not out.exists()


def test_export_takes_a_shipped_policy_like_eval_and_render(tmp_path, capsys, monkeypatch):
    from piars.experiment.pretrained import available

    name = available()[0]
    monkeypatch.chdir(tmp_path)
    assert main(["export", "--pretrained", name]) == 0
    assert f"to {name}.pt" in capsys.readouterr().out
    _, meta = load_exported(tmp_path / f"{name}.pt")
    assert meta["env_id"].startswith("piars/")
    assert main(["export"]) == 2  # RUN_DIR or --pretrained: exactly one
    assert "exactly one" in capsys.readouterr().err
