"""Write a video of a policy (or action 0) from an environment's tracking camera.

    python -m piars.experiment.video --env piars/FlatGround-v0 --seconds 10 --out walk.mp4

MP4 goes through imageio-ffmpeg; if that is missing (or the name ends in .gif) a GIF is written.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import gymnasium
import imageio.v2 as imageio
import numpy as np

import piars.envs  # noqa: F401  (registers the environments)
from piars.errors import ConfigError

VIDEO_SUFFIXES = (".mp4", ".gif")


def check_video_path(path: str | Path) -> None:
    """A one-line ConfigError for a video name this writer cannot encode (ffmpeg would fail on
    it only after the filming, with a "Broken pipe")."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ConfigError(f"--out {str(path)!r}: the video format {suffix or '(none)'!r} is not "
                          f"written (allowed: {', '.join(VIDEO_SUFFIXES)})")


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write RGB uint8 frames (H, W, 3); returns the path written (GIF if MP4 is impossible)."""
    check_video_path(path)
    if not frames:
        raise ConfigError("video: no frames to write")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() != ".gif":
        try:
            # Even sizes for the H.264 encoder; macro_block_size=1 keeps the frames as they are.
            with imageio.get_writer(path, fps=fps, codec="libx264", quality=7,
                                    macro_block_size=1, pixelformat="yuv420p") as writer:
                for frame in frames:
                    h, w = frame.shape[0] // 2 * 2, frame.shape[1] // 2 * 2
                    writer.append_data(np.ascontiguousarray(frame[:h, :w, :3]))
            return path
        except (ImportError, RuntimeError, ValueError) as exc:  # no ffmpeg backend
            print(f"video: MP4 unavailable ({exc}); writing a GIF instead", file=sys.stderr)
            path = path.with_suffix(".gif")
    imageio.mimsave(path, [f[:, :, :3] for f in frames], duration=1.0 / fps, loop=0)
    return path


def record(env_id: str, seconds: float, out: str | Path, seed: int = 0,
           policy: Callable[[dict], np.ndarray] | None = None, **env_kwargs) -> Path:
    """Roll out `policy` (default: action 0) for up to `seconds` and write the video."""
    if not seconds > 0:
        raise ConfigError(f"--seconds must be > 0, got {seconds}")
    check_video_path(out)
    if env_id not in gymnasium.registry:
        known = ", ".join(k for k in gymnasium.registry if k.startswith("piars/"))
        raise ConfigError(f"--env must be a registered environment ({known}), got {env_id!r}")
    env = gymnasium.make(env_id, render_mode="rgb_array", **env_kwargs)
    base = env.unwrapped
    dt = float(getattr(getattr(base, "config", None), "policy_dt_s", 0.05))
    obs, _ = env.reset(seed=seed)
    frames = [env.render()]
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(int(round(seconds / dt))):
        action = zero if policy is None else policy(obs)
        obs, _, terminated, truncated, info = env.step(action)
        frames.append(env.render())
        if terminated or truncated:
            print(f"video: episode ended after {info.get('time_s', 0):.2f} s: "
                  f"{info.get('termination_reason')}", file=sys.stderr)
            break
    env.close()
    return write_video(frames, out, fps=1.0 / dt)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write a video of an environment rollout.")
    parser.add_argument("--env", default="piars/FlatGround-v0")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--out", default="walk.mp4")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        kwargs = {"time_limit_s": args.seconds + 1.0} if args.env == "piars/FlatGround-v0" else {}
        path = record(args.env, args.seconds, args.out, seed=args.seed, **kwargs)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
