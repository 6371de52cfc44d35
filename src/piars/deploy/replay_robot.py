"""A recorded log as a `Robot`, and the recorder that writes such logs.

A log is one ``.npz`` file (format ``piars-log/1``) of T steps: ``depth_front_m`` and
``depth_rear_m`` (T, H, W) float32 raw frames in metres, ``proprio`` (T, 48), ``time_s`` (T,),
``commands`` (T, 20) (what the recording policy sent after seeing step t), ``goal`` (T, 2) when
the task has one, and ``policy_dt_s``. `ReplayRobot` serves the readings in order and collects the
commands it is sent, so a policy can be checked against the recorded commands offline.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from piars.deploy.robot import Robot, SensorReading
from piars.errors import ConfigError

LOG_FORMAT = "piars-log/1"
_REQUIRED = ("depth_front_m", "depth_rear_m", "proprio", "time_s", "commands")


class LogRecorder:
    """Collects (reading, command) pairs; use as a `ControlLoop` ``on_step`` callback."""

    def __init__(self, policy_dt_s: float = 0.05) -> None:
        self.policy_dt_s = float(policy_dt_s)
        self.readings: list[SensorReading] = []
        self.commands: list[np.ndarray] = []

    def add(self, reading: SensorReading, command: np.ndarray) -> None:
        self.readings.append(reading)
        self.commands.append(np.asarray(command, np.float32).copy())

    def __call__(self, step: int, reading: SensorReading, command: np.ndarray) -> None:
        del step
        self.add(reading, command)

    def __len__(self) -> int:
        return len(self.readings)

    def arrays(self) -> dict[str, np.ndarray]:
        if not self.readings:
            raise ConfigError("log: nothing recorded")
        r = self.readings
        out = {
            "format": np.array(LOG_FORMAT),
            "policy_dt_s": np.array(self.policy_dt_s),
            "depth_front_m": np.stack([x.depth_front_m for x in r]).astype(np.float32),
            "depth_rear_m": np.stack([x.depth_rear_m for x in r]).astype(np.float32),
            "proprio": np.stack([x.proprio for x in r]).astype(np.float32),
            "time_s": np.array([x.time_s for x in r], np.float64),
            "commands": np.stack(self.commands).astype(np.float32),
        }
        if r[0].goal is not None:
            out["goal"] = np.stack([x.goal for x in r]).astype(np.float32)
        return out

    def save(self, path: Path | str, compress: bool = True) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        (np.savez_compressed if compress else np.savez)(path, **self.arrays())
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def load_log(path: Path | str) -> dict[str, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"log {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            log = {k: data[k] for k in data.files}
    except (OSError, ValueError):
        raise ConfigError(f"log {str(path)!r} is not an npz file") from None
    if str(log.get("format", "")) != LOG_FORMAT:
        raise ConfigError(f"log {str(path)!r}: format must be {LOG_FORMAT!r}")
    missing = [k for k in _REQUIRED if k not in log]
    if missing:
        raise ConfigError(f"log {str(path)!r}: missing arrays {missing} (needed: {_REQUIRED})")
    return log


class ReplayRobot(Robot):
    """Plays a log back: step t's reading, then the command the policy sends for it."""

    def __init__(self, log: Path | str | dict[str, np.ndarray]) -> None:
        self.log = load_log(log) if not isinstance(log, dict) else log
        self.length = int(len(self.log["proprio"]))
        self.policy_dt_s = float(self.log.get("policy_dt_s", 0.05))
        self.recorded_commands = np.asarray(self.log["commands"], np.float32)
        self.sent: list[np.ndarray] = []
        self.index = 0

    def reset(self) -> SensorReading:
        self.index = 0
        self.sent = []
        return self.read_sensors()

    def read_sensors(self) -> SensorReading:
        if self.index >= self.length:
            raise RuntimeError("ReplayRobot: the log is exhausted")
        t = self.index
        goal = self.log.get("goal")
        return SensorReading(self.log["depth_front_m"][t], self.log["depth_rear_m"][t],
                             self.log["proprio"][t], float(self.log["time_s"][t]),
                             None if goal is None else goal[t])

    def send_command(self, command: np.ndarray) -> None:
        self.sent.append(np.asarray(command, np.float32).copy())
        self.index += 1

    def stop_reason(self) -> str | None:
        return "log_end" if self.index >= self.length else None

    @property
    def sent_commands(self) -> np.ndarray:
        return np.stack(self.sent) if self.sent else np.zeros((0, 0), np.float32)
