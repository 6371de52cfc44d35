"""A video of a run folder's policy:

    piars render RUN_DIR [--out PATH] [--seconds S] [--episodes N] [--task ID] [--seed S]

One rollout of the latest checkpoint's policy (as in `piars eval`), filmed by the task's video
camera (`piars.envs.rendering.video_view`: a chase camera on the stone courses, looking down on
the robot on indoor navigation, with the goal and the geodesic path to it drawn; the finish
line or stone is outlined on the courses), with both depth images the policy sees inset at the
top (front camera left,
belly camera right; near = white, far = black, each tile stretched to its own depth range) and
the commanded footholds drawn: for each leg
(FR red, FL green, RR blue, RL yellow) the landing target the controller is steering that foot
to, a filled dot while the leg swings and a ring while it stands. MP4 by default
(``RUN_DIR/videos/rollout.mp4``), GIF when the name ends in .gif or ffmpeg is missing
(`piars.experiment.video.write_video`).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from piars.envs.control.gait import LegState
from piars.envs.rendering import (  # noqa: F401  (re-exported for callers of this module)
    INSET_SCALE,
    LEG_COLORS_RGB,
    compose_frame,
    depth_inset,
    draw_markers,
    project_px,
    task_markers,
)
from piars.errors import ConfigError
from piars.experiment.evaluate import check_compatible, task_env_args
from piars.experiment.pretrained import resolve_run_dir
from piars.experiment.run_folder import load_trained_policy, make_policy_env
from piars.experiment.video import check_video_path, write_video
from piars.runtime.threads import limit_threads


def commanded_footholds_world(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """World positions (4, 3) of the controller's landing targets, and which legs swing."""
    # loaded when a video is made, not when the CLI starts
    from piars.envs.robot.laikago import TOE_RADIUS_M

    ctrl = env.controller
    robot = env.robot
    yaw = float(robot.rpy()[2])
    c, s = math.cos(yaw), math.sin(yaw)
    xy = ctrl.landing_xy @ np.array([[c, s], [-s, c]])  # yaw frame -> world, row vectors
    base = robot.base_position_world
    z = base[2] - ctrl.com_height_m + TOE_RADIUS_M + ctrl.landing_dz
    points = np.c_[base[0] + xy[:, 0], base[1] + xy[:, 1], z]
    swinging = np.asarray(ctrl.gait.leg_states) == LegState.SWING
    return points, swinging


def _scene_with_markers(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """The task's video view of the scene with the goal, path or finish drawn, and the
    world -> clip matrix for drawing more."""
    view = env.video_view()
    rgb, _ = env.camera_image(view)
    h, w = rgb.shape[:2]
    clip_from_world = view.clip_from_world(w / h)
    draw_markers(rgb, clip_from_world,
                 task_markers(env.task, env.scene, env.robot.base_position_world))
    return rgb, clip_from_world


def render_run(run_dir: Path | str, out: Path | str | None = None, seconds: float = 10.0,
               task: str | None = None, seed: int = 0, episodes: int = 1) -> Path:
    """Film `episodes` episodes (environment seeds seed, seed + 1, ...), each up to `seconds`,
    one after the other in one video."""
    if not seconds > 0:
        raise ConfigError(f"--seconds: must be > 0, got {seconds}")
    if episodes < 1:
        raise ConfigError(f"--episodes: must be >= 1, got {episodes}")
    out = Path(out) if out is not None else Path(run_dir) / "videos" / "rollout.mp4"
    check_video_path(out)  # before the minutes of filming, not after
    trained = load_trained_policy(run_dir)
    env_id, kwargs, max_steps = task_env_args(
        trained, task, seconds + 1.0 if (task or trained.env_id).startswith("piars/") else None)
    env = make_policy_env(env_id, kwargs, max_steps, trained.env_id)
    frames: list[np.ndarray] = []
    try:
        check_compatible(trained, env, env_id)
        base = env.unwrapped
        if not hasattr(base, "controller") or not hasattr(base, "world"):
            raise ConfigError(f"--task {env_id!r}: piars render films piars locomotion tasks")
        dt = float(base.config.policy_dt_s)
        for episode in range(episodes):
            label = env_id if episodes == 1 else f"{env_id} ep {episode + 1}/{episodes}"
            frames += _film_episode(env, trained, seed + episode, seconds, dt, label)
    finally:
        env.close()
    return write_video(frames, out, fps=1.0 / dt)


def _film_episode(env: Any, trained: Any, seed: int, seconds: float, dt: float,
                  label: str) -> list[np.ndarray]:
    base = env.unwrapped
    cameras = [cam.name for cam in getattr(base, "cameras", ())]
    obs, info = env.reset(seed=seed)
    frames = []
    total = 0.0
    for step in range(int(round(seconds / dt)) + 1):
        rgb, clip_from_world = _scene_with_markers(base)
        points, swinging = commanded_footholds_world(base)
        insets = [(key, depth_inset(obs[key])) for key in cameras if key in obs]
        caption = (f"{label}  t={step * dt:5.2f} s  return={total:6.3f}  "
                   f"distance={info.get('distance_travelled_m', 0.0):5.2f} m")
        h, w = rgb.shape[:2]
        frames.append(compose_frame(rgb, insets, project_px(clip_from_world, w, h, points),
                                    swinging, caption))
        if step * dt >= seconds:
            break
        obs, reward, terminated, truncated, info = env.step(trained.act(obs))
        total += float(reward)
        if terminated or truncated:
            rgb, _ = _scene_with_markers(base)
            frames.append(compose_frame(rgb, [], None, None,
                                        f"{label}: {info.get('termination_reason')} after "
                                        f"{info.get('time_s', 0.0):.2f} s"))
            print(f"render: episode (seed {seed}) ended after {info.get('time_s', 0.0):.2f} s: "
                  f"{info.get('termination_reason')}", file=sys.stderr)
            break
    return frames


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "render", help="a video of a run's policy with its depth images and footholds",
        description="Film one rollout of RUN_DIR's latest policy from a tracking camera, with "
                    "both depth images inset and the commanded footholds drawn.")
    p.add_argument("run_dir", metavar="RUN_DIR", nargs="?")
    p.add_argument("--pretrained", metavar="NAME", help="a policy shipped with piars instead "
                   "of RUN_DIR (default --out: NAME.mp4 in the current folder)")
    p.add_argument("--out", metavar="PATH",
                   help="video file, .mp4 or .gif (default RUN_DIR/videos/rollout.mp4)")
    p.add_argument("--seconds", type=float, default=10.0, metavar="S",
                   help="seconds filmed per episode")
    p.add_argument("--episodes", type=int, default=1, metavar="N",
                   help="episodes filmed one after the other (seeds S, S+1, ...)")
    p.add_argument("--task", metavar="ID", help="environment id (default: the training task)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="environment seed of the first episode")
    p.set_defaults(func=cmd_render)


def cmd_render(args: argparse.Namespace) -> int:
    limit_threads()  # this process rolls out: one BLAS and one torch thread, as a worker
    run_dir, shipped = resolve_run_dir(args.run_dir, args.pretrained)
    out = args.out if args.out is not None or not shipped else f"{args.pretrained}.mp4"
    print(render_run(run_dir, out, args.seconds, args.task, args.seed, args.episodes))
    return 0
