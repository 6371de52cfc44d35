"""Per-step compute time of a deployed policy on one core with 640x480 depth frames.

    OPENBLAS_NUM_THREADS=1 python benchmarks/deploy_latency.py [--run-dir RUN_DIR] [--steps N]

Frames: raw 640x480 renders of both simulated cameras with the sensor-noise model (about 1 % of
pixels dropped at random plus edge dropout, so the holes are spread over the whole frame, as on a
RealSense), recorded from the simulator (`piars.deploy.SimRobot`) on the easy stepping stones.
Without --run-dir a `piars_tiny` run (one PI-ARS iteration) is made in a temporary folder: the
time does not depend on the weights. Printed, in ms per control step (both cameras and the network):

- exported, NS pipeline + module: `ExportedPolicy` (the training depth pipeline, NS
  in-painting and down-sampling, on the robot, then the TorchScript module on the 24x32
  frames); the deployment path;
- TorchScript on 24x32 frames: the module alone (its share of the deploy path);
- training-time path: process_depth + the engine's normaliser + the network (the reference);
- in-painting of one raw front frame and of one rear frame: ours (`piars.envs.inpaint`, what
  the pipeline runs), and ``cv2.inpaint`` on the same front frame (equal values; the ratio of
  the two is the speed-up), and process_depth of one frame;
- a real-time `ControlLoop` at 20 Hz on the replayed frames (overruns, p99).
The goal is at most 5 ms per step, so the 20 Hz loop keeps its rate with room to spare.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

ENV_ID = "piars/EasySteppingStones-v1"


def make_tiny_run(run_dir: Path) -> Path:
    from piars.config import load_config
    from piars.experiment.runner import Runner

    with Runner(load_config("piars_tiny", overrides=[f"env.id={ENV_ID}"]), run_dir) as runner:
        runner.train()
    return run_dir


def timed(fn, items, steps: int) -> np.ndarray:
    for item in items[:3]:
        fn(item)  # warm-up: TorchScript optimises on the first calls
    out = np.empty(steps)
    for i in range(steps):
        item = items[i % len(items)]
        t0 = time.perf_counter()
        fn(item)
        out[i] = time.perf_counter() - t0
    return out * 1e3


def row(name: str, ms: np.ndarray) -> str:
    return (
        f"{name:<40}{ms.mean():>8.2f}{np.percentile(ms, 50):>8.2f}"
        f"{np.percentile(ms, 99):>8.2f}{ms.max():>8.2f}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", help="a run folder (default: a fresh piars_tiny run)")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--frames", type=int, default=6, help="distinct recorded readings")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    from piars.deploy import (
        ControlLoop,
        ExportedPolicy,
        LogRecorder,
        ReplayRobot,
        SimRobot,
        TrainingTimePolicy,
    )
    from piars.envs.depth import DepthRange, process_depth
    from piars.experiment.export import export_policy
    from piars.experiment.run_folder import load_trained_policy

    tmp = tempfile.TemporaryDirectory()
    run_dir = Path(args.run_dir) if args.run_dir else make_tiny_run(Path(tmp.name) / "run")
    trained = load_trained_policy(run_dir)
    exported = export_policy(run_dir, Path(tmp.name) / "policy.pt")["torchscript"]

    robot = SimRobot(
        trained.env_id if args.run_dir else ENV_ID, seed=1, env_kwargs={"time_limit_s": 10.0}
    )
    reference = TrainingTimePolicy(trained)
    recorder = LogRecorder(robot.policy_dt_s)
    with robot:
        ControlLoop(robot, reference, realtime=False, on_step=recorder).run(max_steps=args.frames)
    readings = recorder.readings
    holes = np.mean([(r.depth_front_m == 0).mean() for r in readings])
    holes_rear = np.mean([(r.depth_rear_m == 0).mean() for r in readings])

    policy = ExportedPolicy(exported)
    module = policy.module
    front_range = DepthRange(*policy.ranges["depth_front"])
    rear_range = DepthRange(*policy.ranges["depth_rear"])
    small = [
        (
            torch.from_numpy(process_depth(r.depth_front_m, front_range)),
            torch.from_numpy(process_depth(r.depth_rear_m, rear_range)),
            torch.from_numpy(r.proprio),
        )
        for r in readings
    ]

    def module_step(item):
        with torch.inference_mode():
            module(*item)

    def inpaint_one(r):  # the pipeline without the down-sampling: clip and fill only
        process_depth(r.depth_front_m, front_range, output_shape=r.depth_front_m.shape)

    def inpaint_rear(r):
        process_depth(r.depth_rear_m, rear_range, output_shape=r.depth_rear_m.shape)

    import cv2

    cv2.setNumThreads(1)
    near_m, far_m = policy.ranges["depth_front"]
    opencv_inputs = []
    for r in readings:
        missing = ~((r.depth_front_m >= near_m) & (r.depth_front_m < np.inf))
        source = np.minimum(r.depth_front_m, far_m).astype(np.float32)
        source[missing] = 0.0
        opencv_inputs.append((source, missing.astype(np.uint8)))

    def opencv_inpaint_one(item):
        cv2.inpaint(item[0], item[1], 1, cv2.INPAINT_NS)

    results = [
        ("exported, NS pipeline + module (deploy)", timed(policy, readings, args.steps)),
        ("TorchScript on 24x32 frames", timed(module_step, small, args.steps)),
        ("training-time path (reference)", timed(reference, readings, args.steps)),
        ("our NS in-paint (clip + fill), front frame", timed(inpaint_one, readings, args.steps)),
        ("our NS in-paint (clip + fill), rear frame", timed(inpaint_rear, readings, args.steps)),
        (
            "cv2.inpaint NS r=1, one frame (same values)",
            timed(opencv_inpaint_one, opencv_inputs, args.steps),
        ),
        (
            "process_depth, one 640x480 frame",
            timed(lambda r: process_depth(r.depth_front_m, front_range), readings, args.steps),
        ),
    ]
    print(
        f"torch {torch.__version__}, 1 thread; frames {readings[0].depth_front_m.shape}, "
        f"{holes:.1%} of front and {holes_rear:.1%} of rear pixels missing; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    print(f"{'ms per step':<40}{'mean':>8}{'p50':>8}{'p99':>8}{'max':>8}")
    for name, ms in results:
        print(row(name, ms))

    replay = ReplayRobot(recorder.arrays())
    loop_steps = max(len(readings), 1)
    stats_all = []
    for _ in range(max(args.steps // (loop_steps * 4), 1)):
        stats_all.append(ControlLoop(replay, policy, rate_hz=20.0).run())
    steps = sum(s.steps for s in stats_all)
    overruns = sum(s.overruns for s in stats_all)
    p99 = max(s.step_ms["p99"] for s in stats_all)
    print(
        f"real-time loop at 20 Hz on the replayed frames: {steps} steps, {overruns} overruns, "
        f"worst p99 step {p99:.2f} ms"
    )
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
