"""Representation check (docs/NETWORKS.md): does PI training make z_t more informative?

1. Collect episodes on a task (default: uneven stepping stones) with a behaviour policy: the
   nominal gait (action 0) plus per-episode random offsets and per-step Gaussian noise, which
   mimics the spread of ES perturbations. Each step also records the distance from the base
   to the next gap ahead (scanning the scene's ground height along world x).
2. Split by episode into train and test; train phi and the auxiliary networks with the PI
   losses on replay sub-trajectories of the train episodes.
3. Fit ridge-regression probes from z_t on the train episodes and report R^2 on the test
   episodes, for the next k rewards and the distance to the next gap, for the PI-trained
   encoder and for the same encoder at its random initialisation.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/pi_representation.py
     [--episodes 300] [--horizon 100] [--pi-steps 1000] [--batch 256] [--cache data.pkl]
     [--reward-normalization running|none] [--critic dot|cosine] [--temperature 1.0]
"""

from __future__ import annotations

import argparse
import copy
import pickle
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import piars  # noqa: F401  (registers the environments)
from piars.algos.pi import PIConfig, PITrainer
from piars.nets.policy import VisualPolicyConfig, build_policy
from piars.runtime.replay import ReplayBuffer

GAP_SCAN_M = 2.0
GAP_STEP_M = 0.01


def distance_to_next_gap_m(scene, x_m: float, y_m: float) -> float:
    """Metres along world +x to the first point over a gap; GAP_SCAN_M if none in range."""
    for d in np.arange(0.0, GAP_SCAN_M, GAP_STEP_M):
        if not np.isfinite(scene.ground_height_m(x_m + d, y_m)):
            return float(d)
    return GAP_SCAN_M


def collect(env_id: str, episodes: int, horizon: int, seed: int):
    env = gym.make(env_id, max_episode_steps=horizon)
    rng = np.random.default_rng(seed)
    data = []
    for episode in range(episodes):
        obs, info = env.reset(seed=seed * 100_000 + episode)
        scene = env.unwrapped.scene
        offset = rng.normal(0.0, 0.3, env.action_space.shape)
        observations, actions, rewards, gaps = [obs], [], [], []
        pos = info["base_position"]
        gaps.append(distance_to_next_gap_m(scene, pos[0], pos[1]))
        while True:
            action = np.clip(offset + rng.normal(0.0, 0.2, env.action_space.shape), -1, 1)
            obs, reward, terminated, truncated, info = env.step(action.astype(np.float32))
            pos = info["base_position"]
            observations.append(obs)
            actions.append(action)
            rewards.append(reward)
            gaps.append(distance_to_next_gap_m(scene, pos[0], pos[1]))
            if terminated or truncated:
                break
        stacked = {key: np.stack([o[key] for o in observations]) for key in observations[0]}
        data.append((stacked, np.array(actions, np.float32), np.array(rewards, np.float32),
                     np.array(gaps, np.float32)))
    spaces = env.observation_space, env.action_space
    env.close()
    return data, spaces


def probe_features(encoder, data, k: int):
    """z_t for every step with k rewards ahead, with targets (next k rewards, gap distance)."""
    zs, rewards, gaps = [], [], []
    with torch.no_grad():
        for obs, _, r, gap in data:
            steps = len(r) - k + 1
            if steps <= 0:
                continue
            batch = {key: value[:steps] for key, value in obs.items()
                     if key in encoder.observation_shapes}
            zs.append(encoder(batch).numpy())
            rewards.append(np.stack([r[t:t + k] for t in range(steps)]))
            gaps.append(gap[:steps])
    return np.concatenate(zs), np.concatenate(rewards), np.concatenate(gaps)


def ridge_r2(x_train, y_train, x_test, y_test, alpha: float = 1e-2) -> float:
    """Mean R^2 over the target columns of a ridge probe (features standardised)."""
    mean, std = x_train.mean(0), x_train.std(0) + 1e-6
    a_train = np.c_[(x_train - mean) / std, np.ones(len(x_train))]
    a_test = np.c_[(x_test - mean) / std, np.ones(len(x_test))]
    y_train = y_train.reshape(len(y_train), -1)
    y_test = y_test.reshape(len(y_test), -1)
    reg = alpha * len(a_train) * np.eye(a_train.shape[1])
    reg[-1, -1] = 0.0
    w = np.linalg.solve(a_train.T @ a_train + reg, a_train.T @ y_train)
    residual = ((a_test @ w - y_test) ** 2).mean(0)
    return float(np.mean(1.0 - residual / (y_test.var(0) + 1e-12)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--env", default="piars/UnevenSteppingStones-v0")
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--horizon", type=int, default=100)
    parser.add_argument("--pi-steps", type=int, default=1000)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--k", type=int, default=5)
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--critic", default="dot", choices=("dot", "cosine"))
    parser.add_argument("--temperature", type=float, default=1.0,
                        help="divides the logits of the cosine critic")
    parser.add_argument("--reward-weight", type=float, default=1.0)
    parser.add_argument("--reward-normalization", default="running", choices=("running", "none"))
    parser.add_argument("--init", default="scaled", choices=("scaled", "torch"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", type=Path, default=None,
                        help="pickle of the collected episodes: read if it exists, else written")
    args = parser.parse_args()
    torch.set_num_threads(1)

    t0 = time.perf_counter()
    if args.cache is not None and args.cache.is_file():
        data, (obs_space, act_space) = pickle.loads(args.cache.read_bytes())
    else:
        data, (obs_space, act_space) = collect(args.env, args.episodes, args.horizon, args.seed)
        if args.cache is not None:
            args.cache.write_bytes(pickle.dumps((data, (obs_space, act_space))))
    steps = sum(len(d[1]) for d in data)
    print(f"collected {len(data)} episodes, {steps} steps in {time.perf_counter() - t0:.0f} s")
    split = int(0.75 * len(data))
    train, test = data[:split], data[split:]

    # The encoder of the full policy, so that it starts as in training (policy.init).
    encoder = build_policy(VisualPolicyConfig(init=args.init), obs_space, act_space,
                           torch.Generator().manual_seed(args.seed)).encoder
    replay = ReplayBuffer(steps + len(data), args.k, encoder.observation_shapes,
                          int(act_space.shape[0]), depth_keys=encoder.camera_keys)
    for obs, actions, rewards, _ in train:
        replay.add_episode({key: obs[key] for key in encoder.observation_shapes}, actions,
                           rewards)
    test_replay = ReplayBuffer(steps + len(data), args.k, encoder.observation_shapes,
                               int(act_space.shape[0]), depth_keys=encoder.camera_keys)
    for obs, actions, rewards, _ in test:
        test_replay.add_episode({key: obs[key] for key in encoder.observation_shapes}, actions,
                                rewards)
    rng = np.random.default_rng(args.seed)
    encoder.normalizer.update(replay.sample(min(4096, 8 * replay.num_valid_starts), rng)["obs"])
    random_encoder = copy.deepcopy(encoder)

    trainer = PITrainer(encoder, int(act_space.shape[0]),
                        PIConfig(k=args.k, batch_size=args.batch, learning_rate=args.lr,
                                 critic=args.critic, temperature=args.temperature,
                                 reward_weight=args.reward_weight,
                                 reward_normalization=args.reward_normalization),
                        torch.Generator().manual_seed(args.seed + 1))
    held_out = test_replay.sample(args.batch, np.random.default_rng(args.seed + 2))
    t0 = time.perf_counter()
    for step in range(1, args.pi_steps + 1):
        metrics = trainer.step(replay.sample(args.batch, rng))
        if step % max(1, args.pi_steps // 5) == 0:
            test_metrics = trainer.evaluate(held_out)
            print(f"PI step {step}: train infonce {metrics['pi/infonce']:.3f} reward "
                  f"{metrics['pi/reward']:.4f} accuracy {metrics['pi/accuracy']:.3f}; "
                  f"held-out infonce {test_metrics['pi/infonce']:.3f} "
                  f"reward {test_metrics['pi/reward']:.4f}")
    print(f"PI training: {time.perf_counter() - t0:.0f} s")

    for name, enc in (("random encoder", random_encoder), ("PI-trained encoder", encoder)):
        z_train, r_train, g_train = probe_features(enc, train, args.k)
        z_test, r_test, g_test = probe_features(enc, test, args.k)
        r2_reward = ridge_r2(z_train, r_train, z_test, r_test)
        r2_gap = ridge_r2(z_train, g_train, z_test, g_test)
        saturated = float((np.abs(z_test) > 0.95).mean())
        print(f"{name}: probe R^2 next {args.k} rewards {r2_reward:.3f}, "
              f"distance to next gap {r2_gap:.3f} (train {len(z_train)}, test {len(z_test)}); "
              f"mean |z| {np.abs(z_test).mean():.3f}, share |z| > 0.95 {saturated:.3f}")


if __name__ == "__main__":
    main()
