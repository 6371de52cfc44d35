"""Policies the control loop can call: reading -> command.

- `ExportedPolicy`: the file `piars export` writes. The robot side runs each raw frame
  through the training depth pipeline (`piars.envs.depth.process_depth`: clip, OpenCV's NS
  in-painting computed by `piars.envs.inpaint`, area down-sampling to 24x32), and the
  TorchScript module does the rest (normalisation, networks): the same pipeline as training,
  so the command matches the training-time policy to 1e-5.
- `TrainingTimePolicy`: the run folder's policy exactly as the training rollouts ran it
  (process_depth on each frame, the engine's normaliser, the network), the reference.

Both keep the frame stack (oldest first) for policies trained on stacked frames: each step's
frame goes through the depth pipeline once and joins the stack, which starts full of the
first frame, as in the simulator.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch

from piars.deploy.robot import SensorReading
from piars.envs.depth import DepthRange, process_depth, warm_up_inpainting
from piars.errors import ConfigError
from piars.nets.exported import load_exported


class _FrameStacks:
    def __init__(self, size: int) -> None:
        self.size = max(int(size), 1)
        self.front: deque = deque(maxlen=self.size)
        self.rear: deque = deque(maxlen=self.size)

    def reset(self) -> None:
        self.front.clear()
        self.rear.clear()

    def push(self, front: Any, rear: Any) -> None:
        for stack, frame in ((self.front, front), (self.rear, rear)):
            while len(stack) < self.size - 1:
                stack.append(frame)
            stack.append(frame)


def _pipeline(raw: np.ndarray, depth_range: Any) -> np.ndarray:
    """The training depth pipeline on one raw frame, or on each frame of a (C, H, W) stack."""
    raw = np.asarray(raw)
    if raw.ndim == 3:  # a (C, H, W) stack of raw frames
        return np.stack([process_depth(frame, depth_range) for frame in raw])
    return process_depth(raw, depth_range)


class ExportedPolicy:
    """Callable(reading) -> command (20,) float32 from an exported TorchScript file."""

    def __init__(self, path: Path | str, torch_threads: int | None = 1) -> None:
        if torch_threads is not None:
            torch.set_num_threads(int(torch_threads))
        self.module, self.metadata = load_exported(path)
        cams = self.metadata.get("cameras", {})
        try:
            self.ranges = {k: (float(cams[k]["near_m"]), float(cams[k]["far_m"]))
                           for k in ("depth_front", "depth_rear")}
        except KeyError:
            raise ConfigError(f"exported policy {str(path)!r}: metadata lacks the camera "
                              "ranges (re-export it)") from None
        self.frame_stack = int(cams["depth_front"].get("frame_stack", 1))
        self._depth_ranges = {k: DepthRange(*r) for k, r in self.ranges.items()}
        warm_up_inpainting()  # not inside the first control step
        self.policy_dt_s = float(self.metadata.get("policy_dt_s", 0.05))
        self._stacks = _FrameStacks(self.frame_stack)

    def reset(self) -> None:
        self._stacks.reset()

    def _frames(self, reading: SensorReading) -> tuple[torch.Tensor, torch.Tensor]:
        """The raw frames through the training depth pipeline."""
        front = _pipeline(reading.depth_front_m, self._depth_ranges["depth_front"])
        rear = _pipeline(reading.depth_rear_m, self._depth_ranges["depth_rear"])
        return (torch.from_numpy(np.ascontiguousarray(front, dtype=np.float32)),
                torch.from_numpy(np.ascontiguousarray(rear, dtype=np.float32)))

    @torch.inference_mode()
    def __call__(self, reading: SensorReading) -> np.ndarray:
        front, rear = self._frames(reading)
        proprio = torch.from_numpy(np.ascontiguousarray(reading.proprio, dtype=np.float32))
        goal = None if reading.goal is None else torch.from_numpy(
            np.ascontiguousarray(reading.goal, dtype=np.float32))
        if self.frame_stack == 1:
            return self.module(front, rear, proprio, goal).numpy()
        self._stacks.push(front, rear)
        return self.module(torch.stack(list(self._stacks.front)),
                           torch.stack(list(self._stacks.rear)), proprio, goal).numpy()


class TrainingTimePolicy:
    """Callable(reading) -> command with the training code path (the reference)."""

    def __init__(self, trained: Any) -> None:
        warm_up_inpainting()
        self.trained = trained
        cams = trained.camera_configs
        self.ranges = {k: DepthRange(c.near_m, c.far_m) for k, c in cams.items()}
        self.frame_stack = max([c.frame_stack for c in cams.values()] or [1])
        self._stacks = _FrameStacks(self.frame_stack)

    def reset(self) -> None:
        self._stacks.reset()

    def observation(self, reading: SensorReading) -> dict[str, np.ndarray]:
        front = process_depth(reading.depth_front_m, self.ranges["depth_front"])
        rear = process_depth(reading.depth_rear_m, self.ranges["depth_rear"])
        self._stacks.push(front, rear)  # (C, 24, 32) as the environment observes, C >= 1
        front, rear = np.stack(self._stacks.front), np.stack(self._stacks.rear)
        obs = {"depth_front": front, "depth_rear": rear,
               "proprio": np.asarray(reading.proprio, np.float32)}
        if reading.goal is not None:
            obs["goal"] = np.asarray(reading.goal, np.float32)
        return obs

    def __call__(self, reading: SensorReading) -> np.ndarray:
        return np.asarray(self.trained.act(self.observation(reading)), np.float32)
