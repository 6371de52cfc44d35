"""docs/ENV_API.md, generated from the environments themselves.

    python -m piars.env_api > docs/ENV_API.md

Shapes, bounds, horizons, action ranges, termination thresholds and reward constants are read
from the code (the registered specs, the built environments' spaces, the controller's action
table, the tasks' parameters); `tests/test_env_api.py` fails when the committed file differs
from what this module prints, so the reference cannot drift from the code.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

import piars.envs as registry
from piars.envs import height_scan
from piars.envs.control.controller import ACTION_DIM, ACTION_HIGH, ACTION_LOW, ACTION_NAMES
from piars.envs.locomotion_env import (
    MAX_PITCH_RAD,
    MAX_ROLL_RAD,
    MIN_COM_HEIGHT_M,
    PROPRIO_DIM,
    LocomotionEnv,
)
from piars.envs.paper_tasks import CourseTask, NavigationTask
from piars.envs.sensors.cameras import CAMERA_LAYOUTS
from piars.envs.task_interface import ForwardTask

# (first index, last index, name, unit and frame): the order in which LocomotionEnv fills it
PROPRIO_LAYOUT = (
    (0, 0, "estimated CoM height above the ground under the stance feet", "m"),
    (1, 2, "roll, pitch from the IMU", "rad"),
    (3, 5, "estimated CoM velocity (x, y, z), yaw-aligned frame", "m/s"),
    (6, 7, "gyroscope roll and pitch rates, base frame", "rad/s"),
    (8, 19, "foot positions FR, FL, RR, RL x (x, y, z), base frame, from the joint encoders", "m"),
    (20, 23, "foot contacts FR, FL, RR, RL (1 = contact)", "-"),
    (24, 27, "gait phases in [-1, 1) (stance phase, or swing phase - 1)", "-"),
    (28, 47, "previous action (normalised, after clipping)", "-"),
)

INFO_KEYS = (
    ("base_position", "(3,) float64", "ground-truth base position, world frame, m"),
    ("distance_travelled_m", "float", "straight-line distance in x-y from the start, m"),
    ("success", "bool", "the task's success flag (see the task tables)"),
    ("time_s", "float", "simulated time since reset, s"),
    ("termination_reason", "str", "last step of an episode only: a reason of the table above"),
    ("qp_status", "str", "with termination_reason qp_failure: the QP solver's status"),
)

_ACTION_MEANING = {
    "foothold": ("m", "foothold offset from the leg's nominal foothold, yaw-aligned frame "
                      "(z: from the ground under the body)"),
    "swing": ("m", "peak swing height above the higher end of the swing"),
    "com_height": ("m", "desired CoM height (base origin above the ground under the stance feet)"),
    "roll": ("rad", "desired base roll"),
    "pitch": ("rad", "desired base pitch"),
    "twist": ("rad/s", "desired yaw rate"),
}


def _termination_reasons() -> list[tuple[str, str]]:
    return [
        ("fell", f"base less than {MIN_COM_HEIGHT_M} m above the ground under it"),
        ("roll", f"abs(roll) > {MAX_ROLL_RAD} rad"),
        ("pitch", f"abs(pitch) > {MAX_PITCH_RAD} rad"),
        ("invalid_joints", "a knee bent backwards past straight"),
        ("body_contact", "any link other than a lower leg or toe touches the world"),
        ("qp_failure", "the MPC's QP failed (the failing command never reaches the simulator)"),
        ("non_finite_state", "the simulation blew up (the last finite observation is returned)"),
        ("time_limit", "truncated (not terminated) at the task's time limit"),
        ("course_crossed", "stone courses: the base passed the finish line (terminated, success)"),
        ("goal_reached", "indoor navigation: within the goal radius (terminated, success)"),
    ]


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}"


def _reward_and_success(env: LocomotionEnv) -> tuple[str, str]:
    task = env.task
    if isinstance(task, NavigationTask):
        return ("d_{t-1} - d_t: progress along the geodesic (shortest free-path) distance to the "
                "goal, m per step",
                f"base within {task.goal_radius_m:g} m of the goal (straight line): "
                "terminated, goal_reached")
    if isinstance(task, ForwardTask):
        reward = (f"(clip(v_x, -{task.max_speed_mps:g}, {task.max_speed_mps:g}) - "
                  f"{task.yaw_weight:g} abs(yaw)) dt: the base's mean velocity along world +x "
                  "over the step, m/s, capped, minus a heading penalty (yaw, rad), times the "
                  "step's dt = 0.05 s, so a return reads in metres")
        if isinstance(task, CourseTask):
            return reward, "the base crosses the course's finish line: terminated, course_crossed"
        return reward, f"the base moved {task.success_distance_m:g} m along +x (no termination)"
    raise TypeError(f"env_api: no description for task {type(task).__name__}")


def _task_table(env_id: str) -> list[str]:
    env = gym.make(env_id, disable_env_checker=True).unwrapped
    try:
        reward, success = _reward_and_success(env)
        layout = env.camera_layout
        lines = [f"### `{env_id}`", "",
                 (f"Camera layout `{layout}`. " if layout else "")
                 + f"Episode: {env.config.time_limit_s:g} s = `max_episode_steps` "
                 f"{registry.default_episode_steps(env_id)} steps of {env.config.policy_dt_s:g} s. "
                 f"Reward: {reward}. Success: {success}.", "",
                 "| observation key | shape | dtype | bounds | unit, meaning |",
                 "|---|---|---|---|---|"]
        for key, space in env.observation_space.spaces.items():
            low, high = float(np.min(space.low)), float(np.max(space.high))
            if key == "proprio":
                meaning = "m, rad, m/s, rad/s, flags: the `proprio` table above"
            elif key == "goal":
                meaning = "m: the goal relative to the base, yaw-aligned frame (x ahead, y left)"
            else:
                stack = space.shape[0]
                meaning = (f"m: planar depth, {stack} frame{'s' if stack > 1 else ''} "
                           f"(C, H, W){', oldest first' if stack > 1 else ''}")
            lines.append(f"| `{key}` | {tuple(space.shape)} | {space.dtype} | "
                         f"[{_fmt(low)}, {_fmt(high)}] | {meaning} |")
        lines.append("")
        return lines
    finally:
        env.close()


def _height_scan_section(scan_ids: list[str]) -> list[str]:
    """The privileged references: not tasks a robot can run."""
    probe = gym.make(scan_ids[0], disable_env_checker=True)
    try:
        wrapper = probe.env
        while not isinstance(wrapper, height_scan.HeightScanObservation):
            wrapper = wrapper.env
        points = len(wrapper.points_yaw_m)
        size = probe.observation_space.shape[0]
    finally:
        probe.close()
    low, high = height_scan.HEIGHT_RANGE_M
    left, right = height_scan.FOOT_LINES_Y_M[::-1]
    return ["## Privileged references: the true terrain instead of the cameras", "",
            f"{', '.join(f'`{i}`' for i in scan_ids)}: the course of the same name (its newest "
            "version's factory, cameras off, the same courses, rewards and episode ends) seen "
            "through `piars.envs.height_scan.HeightScanObservation`. Not an observation a robot "
            "has: the reference that splits what perception costs from what the search costs "
            "(docs/RESULTS.md). The observation is one flat `Box` "
            f"({size},) float32: {points} surface heights relative to the base (m, clipped to "
            f"[{low:g}, {high:g}], a gap reads {low:g}), along the foot lines y = {left:.3f} m "
            f"(left, first {points // 2}) and y = {right:.3f} m (right), from 0.3 m behind to "
            "1.0 m ahead of the base in the yaw-aligned frame (`scan_start_m`, `scan_end_m`, "
            "`points_per_line` change it), then `proprio` as above. Keyword arguments: those "
            "of the course, except `cameras`.", ""]


def markdown() -> str:
    """The text of docs/ENV_API.md."""
    out = [
        "# The environment API",
        "",
        "Generated by `python -m piars.env_api > docs/ENV_API.md` from the code; "
        "`tests/test_env_api.py` checks that this file is current.",
        "",
        "Every task is a Gymnasium environment registered by `import piars`:",
        "",
        "```python",
        "import gymnasium as gym",
        "import piars  # registers the piars/ ids",
        "",
        'env = gym.make("piars/UnevenSteppingStones-v1")',
        "obs, info = env.reset(seed=0)",
        "obs, reward, terminated, truncated, info = env.step(env.action_space.sample())",
        "```",
        "",
        "Keyword arguments of `gym.make` for every id: `time_limit_s` (episode length; "
        "`env.spec.max_episode_steps` follows it),",
        "`randomize_dynamics` (default True: mass, friction, motor strength, latency, sensor",
        "noise drawn per episode), `render_mode` (None or `\"rgb_array\"`; `\"human\"` raises:",
        "the simulator runs headless), `strict_actions` (default False, see Actions),",
        "`engine` (`\"mujoco\"`, the default, or `\"pybullet\"`, the paper's engine; "
        "docs/ROBOT_AND_CONTROLLER.md),",
        "`config` (a `piars.envs.locomotion_env.LocomotionEnvConfig`); the camera tasks also take",
        "`cameras` (False: proprio only) and `terrain` (the course's config dataclass).",
        "",
        "## Versions: the camera layout",
        "",
        "A version is an observation. The course tasks come in two versions that differ only in",
        "where the front camera looks (`env.unwrapped.camera_layout`; footprints at the nominal",
        "height in docs/TASKS.md, from `python benchmarks/camera_footprint.py`):",
        "",
        "| version | layout | what the cameras see |",
        "|---|---|---|",
        *[f"| `-{version}` | `{name}` | {CAMERA_LAYOUTS[name].description} |"
          for version, name in registry.CAMERA_LAYOUT_OF_VERSION.items()],
        "",
        "Use `-v1`. `-v0` stays for the policies and results made on it (the first learning",
        "campaign, the shipped `uneven_stepping_stones` policy); Gymnasium warns when it is made,",
        "and `piars eval`/`render` refuse to run a policy on a task of the other layout.",
        "",
        "## Actions",
        "",
        f"`Box(-1, 1, ({ACTION_DIM},), float32)`, the high-level command of the MPC controller "
        "(docs/ROBOT_AND_CONTROLLER.md). -1 and 1 map linearly to the physical range below; "
        "0 is the middle of every range (a forward trot at about 0.25 m/s). Entries outside "
        "[-1, 1] are clipped; NaN or inf raises `ValueError` naming the entry; "
        "`strict_actions=True` also raises on entries outside [-1, 1]. Legs: FR, FL, RR, RL "
        "(front/rear, right/left); a leg takes its foothold and swing height from the command "
        "in force when it lifts off.",
        "",
        "| index | name | physical range at -1 .. 1 | unit | meaning |",
        "|---|---|---|---|---|",
    ]
    for i, name in enumerate(ACTION_NAMES):
        unit, meaning = _ACTION_MEANING[name.split("_")[0] if name.startswith(("foothold",
                                                                               "swing"))
                                        else name]
        out.append(f"| {i} | `{name}` | {ACTION_LOW[i]:g} .. {ACTION_HIGH[i]:g} | {unit} | "
                   f"{meaning} |")
    out += ["", "## Observations", "",
            "A dict. Everything the policy sees comes from the simulated sensors and the state "
            "estimator, never from ground truth. Depth images are (C, 24, 32) float32 metres "
            "on every task (C = 1, or 3 stacked frames on moving platforms), after the depth "
            "pipeline of docs/TASKS.md (in-painted, clipped to the camera's range, 2x2 area "
            "down-sampled); `depth_front` is the D435 on the chassis front, `depth_rear` the "
            "L515 under the belly.", "",
            f"`proprio` ({PROPRIO_DIM},) float32:", "",
            "| indices | what | unit |", "|---|---|---|"]
    for first, last, what, unit in PROPRIO_LAYOUT:
        index = f"{first}" if first == last else f"{first}-{last}"
        out.append(f"| {index} | {what} | {unit} |")
    out += ["", "## Tasks", ""]
    scan_ids = [env_id for env_id in registry._ENVIRONMENTS if "HeightScan" in env_id]
    for env_id in registry._ENVIRONMENTS:
        if env_id not in scan_ids:
            out += _task_table(env_id)
    out += _height_scan_section(scan_ids)
    out += ["## Episode ends", "",
            "`terminated` with `info[\"termination_reason\"]` one of the reasons below, or "
            "`truncated` with reason `time_limit`. `gym.make(id, max_episode_steps=N)` with N "
            "below the task's horizon truncates earlier through Gymnasium's `TimeLimit` "
            "(no `termination_reason` then).", "",
            "| reason | when |", "|---|---|"]
    out += [f"| `{name}` | {when} |" for name, when in _termination_reasons()]
    out += ["", "## `info`", "", "| key | type | what |", "|---|---|---|"]
    out += [f"| `{key}` | {kind} | {what} |" for key, kind, what in INFO_KEYS]
    out += ["", "## Rendering", "",
            "`render_mode=\"rgb_array\"`: `env.render()` returns a 360x480x3 uint8 chase-camera "
            "view with the depth images as insets (`config.render_width_px`, "
            "`render_height_px`). `piars render RUN_DIR` films a trained policy.", ""]
    return "\n".join(out)


if __name__ == "__main__":
    print(markdown(), end="")
