"""A privileged reference observation: the true terrain heights ahead, instead of the cameras.

Not a deployable policy's input. A robot has no such scan; this exists to split a learning
gap in two (docs/RESULTS.md, the privileged reference): PI-ARS against ARS on this scan says
what perception costs, this scan against the scripted oracle says what the search costs.

`HeightScanObservation` wraps a course task built without cameras and returns one flat vector:
the surface height along each foot line (the lines through the nominal footholds, left and
right, parallel to the body's heading), sampled from ``scan_start_m`` behind to ``scan_end_m``
ahead of the base in the yaw-aligned frame, relative to the base's height, followed by the
task's proprioceptive state. Over a gap there is no surface: the entry is ``gap_height_m``,
below anything a foot can reach. Heights come from the scene's own lookup at the robot's
actual pose, so they are exact (no noise, no occlusion, no memory needed).

Registered ids: ``piars/<Course>HeightScan-v0`` for the stone courses (their time limits).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator

from piars.envs import task_versions
from piars.envs.control.controller import NOMINAL_FOOTHOLDS_XY
from piars.envs.terrain_view import scene_heights_m
from piars.errors import ConfigError

# The foot lines: y of the left and right nominal footholds in the base frame (m).
FOOT_LINES_Y_M = (float(NOMINAL_FOOTHOLDS_XY[[0, 2], 1].mean()),
                  float(NOMINAL_FOOTHOLDS_XY[[1, 3], 1].mean()))
# Relative heights are cut to this range; a gap reads as the lower end.
HEIGHT_RANGE_M = (-1.0, 0.5)
# The course tasks that have a height-scan reference id, and their registered ids.
SCANNED_COURSES = ("UnevenSteppingStones", "EasySteppingStones", "FourStoneCourse")


class HeightScanObservation(gym.ObservationWrapper):
    """obs -> concat(heights along both foot lines relative to the base (m), proprio)."""

    def __init__(self, env: gym.Env, scan_start_m: float = -0.3, scan_end_m: float = 1.0,
                 points_per_line: int = 27, gap_height_m: float = HEIGHT_RANGE_M[0]) -> None:
        super().__init__(env)
        if not scan_end_m > scan_start_m:
            raise ConfigError(f"height scan: scan_end_m ({scan_end_m}) must be > scan_start_m "
                              f"({scan_start_m})")
        if int(points_per_line) < 2:
            raise ConfigError(f"height scan: points_per_line must be >= 2, got {points_per_line}")
        if not HEIGHT_RANGE_M[0] <= gap_height_m <= HEIGHT_RANGE_M[1]:
            raise ConfigError(f"height scan: gap_height_m must be in {HEIGHT_RANGE_M}, got "
                              f"{gap_height_m}")
        spaces = env.observation_space.spaces
        if "proprio" not in spaces or any(len(s.shape) > 1 for s in spaces.values()):
            raise ConfigError(f"height scan: the task must be built without cameras "
                              f"(cameras=False), its observation keys are {sorted(spaces)}")
        ahead = np.linspace(scan_start_m, scan_end_m, int(points_per_line))
        # (2 * points_per_line, 2) sample points in the yaw-aligned base frame: left line first
        self.points_yaw_m = np.array([(x, y) for y in FOOT_LINES_Y_M[::-1] for x in ahead])
        self.gap_height_m = float(gap_height_m)
        self.extra_keys = tuple(k for k in spaces if k != "proprio")  # a navigation goal
        size = len(self.points_yaw_m) + sum(int(np.prod(spaces[k].shape))
                                            for k in ("proprio", *self.extra_keys))
        low = np.full(size, -np.inf, dtype=np.float32)
        high = np.full(size, np.inf, dtype=np.float32)
        low[:len(self.points_yaw_m)], high[:len(self.points_yaw_m)] = HEIGHT_RANGE_M
        self.observation_space = gym.spaces.Box(low, high, (size,), np.float32)

    def scan_m(self) -> np.ndarray:
        """The heights along the foot lines now, relative to the base (m, gaps at
        ``gap_height_m``): the first part of the observation."""
        base = self.env.unwrapped
        state = base.robot_state()
        c, s = math.cos(state.yaw_rad), math.sin(state.yaw_rad)
        x0, y0, z0 = (float(v) for v in state.base_position_world)
        px, py = self.points_yaw_m[:, 0], self.points_yaw_m[:, 1]
        heights = scene_heights_m(base.scene, x0 + c * px - s * py, y0 + s * px + c * py) - z0
        heights = np.where(np.isfinite(heights), heights, self.gap_height_m)
        return np.clip(heights, *HEIGHT_RANGE_M)

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        parts = [self.scan_m(), observation["proprio"]]
        parts += [np.ravel(observation[k]) for k in self.extra_keys]
        return np.concatenate(parts).astype(np.float32)


def scanned_task_id(env_id: str) -> str | None:
    """For a height-scan reference id, the id of the task whose courses it runs (the newest
    version); None for any other id. Curves of both are on the same courses."""
    for task in SCANNED_COURSES:
        if env_id == f"piars/{task}HeightScan-v0":
            return task_versions(task)[-1]
    return None


def make_height_scan_reference(task: str, scan_start_m: float = -0.3, scan_end_m: float = 1.0,
                               points_per_line: int = 27, **task_kwargs: Any) -> gym.Env:
    """The course task (its newest version's factory: the cameras are off) wrapped in
    `HeightScanObservation`; ``task_kwargs`` go to the task's factory (engine, time_limit_s,
    randomize_dynamics, ...)."""
    if task not in SCANNED_COURSES:
        raise ConfigError(f"height scan: task={task!r}; allowed: {', '.join(SCANNED_COURSES)}")
    if "cameras" in task_kwargs:
        raise ConfigError("height scan: env.kwargs.cameras is not allowed (the reference sees "
                          "the terrain, not the cameras)")
    spec = gym.spec(task_versions(task)[-1])
    factory = load_env_creator(spec.entry_point.factory)  # the task's, without its TimeLimit
    inner = factory(**{**(spec.kwargs or {}), **task_kwargs, "cameras": False})
    return HeightScanObservation(inner, scan_start_m, scan_end_m, points_per_line)
