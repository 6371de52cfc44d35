"""Robot-side runtime for an exported policy.

- `Robot` / `SensorReading` (`piars.deploy.robot`): read sensors (two raw depth frames, the raw
  proprioceptive vector), send a command;
- `ControlLoop` / `LoopStats` (`piars.deploy.loop`): the fixed-rate loop at the policy rate with
  timing statistics (mean, p50, p99, overruns);
- `SimRobot` (`piars.deploy.sim_robot`): a piars simulator with raw 640x480 cameras;
- `ReplayRobot`, `LogRecorder`, `load_log` (`piars.deploy.replay_robot`): recorded npz logs;
- `ExportedPolicy`, `TrainingTimePolicy` (`piars.deploy.policy`): what the loop calls.

docs/DEPLOYMENT.md walks through taking a policy to a robot.
"""

from piars.deploy.loop import ControlLoop, LoopStats
from piars.deploy.policy import ExportedPolicy, TrainingTimePolicy
from piars.deploy.replay_robot import LogRecorder, ReplayRobot, load_log
from piars.deploy.robot import Robot, SensorReading
from piars.deploy.sim_robot import SimRobot

__all__ = ["ControlLoop", "ExportedPolicy", "LogRecorder", "LoopStats", "ReplayRobot", "Robot",
           "SensorReading", "SimRobot", "TrainingTimePolicy", "load_log"]
