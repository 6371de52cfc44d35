"""Cost of the PI pieces at the paper's sizes: one PI step, replay sampling, replay memory.

Two 24x32 depth cameras, 48-d proprio, 20-d action, k = 5, batch 512, Adam 1e-4.
Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/dev/pi_step.py [--threads 1] [--steps 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from piars.algos.pi import PIConfig, PITrainer
from piars.nets.encoder import Encoder, init_parameters
from piars.runtime.replay import ReplayBuffer

SHAPES = {"depth_front": (24, 32), "depth_rear": (24, 32), "proprio": (48,)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--k", type=int, default=5)
    parser.add_argument("--batch", type=int, default=512)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)

    replay = ReplayBuffer(100_000, args.k, SHAPES, action_dim=20)
    print(f"replay: {replay.nbytes / 1e6:.1f} MB preallocated for 100,000 steps "
          f"({replay.nbytes / 100_000:.0f} bytes per step, uint16 depth)")
    t0 = time.perf_counter()
    for _ in range(200):
        length = 100
        obs = {key: rng.uniform(0.3, 3.0, (length + 1, *shape)).astype(np.float32)
               for key, shape in SHAPES.items()}
        replay.add_episode(obs, rng.uniform(-1, 1, (length, 20)), rng.normal(size=length))
    add_s = (time.perf_counter() - t0) / (200 * 101)
    t0 = time.perf_counter()
    for _ in range(20):
        batch = replay.sample(args.batch, rng)
    sample_s = (time.perf_counter() - t0) / 20
    print(f"replay add: {add_s * 1e6:.1f} us per step; sample batch {args.batch}: "
          f"{sample_s * 1e3:.1f} ms")

    encoder = Encoder({"depth_front": (24, 32), "depth_rear": (24, 32)}, proprio_dim=48)
    init_parameters(encoder, torch.Generator().manual_seed(0))
    trainer = PITrainer(encoder, 20, PIConfig(k=args.k, batch_size=args.batch),
                        torch.Generator().manual_seed(1))
    trainer.step(batch)  # warm-up
    t0 = time.perf_counter()
    for _ in range(args.steps):
        trainer.step(batch)
    step_s = (time.perf_counter() - t0) / args.steps
    print(f"PI step (batch {args.batch}, k {args.k}, {args.threads} thread(s)): "
          f"{step_s * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
