"""PPO (stable-baselines3) with the paper's encoder on uneven stepping stones.

    pip install -c constraints.txt -e '.[sb3]'
    OPENBLAS_NUM_THREADS=1 python examples/ppo_stepping_stones.py --timesteps 20000 --envs 2

`piars.sb3.PIARSEncoderExtractor` is phi of PI-ARS (one 3x3 CNN per depth camera, proprio,
linear 128 tanh); `VecNormalize` normalises the observations with running statistics, as the
paper normalises its inputs. The model and the normaliser statistics are saved to --out.
What it costs (2-core development machine shared with other long jobs, load average 6):
one environment step is 1.6 ms of one core (`benchmarks/scaling.py --only 5`, figure 5, in
docs/CLUSTER.md), so 20,000 steps are 20,000 x 1.6 ms = 32 core-seconds of simulation; PPO's
own work dominates:

    OPENBLAS_NUM_THREADS=1 /usr/bin/time python examples/ppo_stepping_stones.py --timesteps 2048

(2 environment processes, the default) ran at 29 steps/s (SB3's `time/fps`: 2,048 steps in 68
s), 107 s of wall time in all with the start-up, 90 core-seconds (44 ms per step, 1.6 of them
the environment's). The default 20,000 steps take 12-16 minutes at that rate (the command above
with 20,000 was at 21 steps/s after 4,096 steps, when it was stopped).
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

import piars  # noqa: F401  (registers the piars/ environments)
from piars.sb3 import PIARSEncoderExtractor


def make_env(seconds: float):
    def build() -> gym.Env:
        importlib.import_module("piars")  # registers the ids in a fresh subprocess too
        # Monitor records each episode's return and length, which SB3 logs (ep_rew_mean)
        return Monitor(gym.make("piars/UnevenSteppingStones-v1", time_limit_s=seconds))
    return build


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--envs", type=int, default=2, help="environment processes")
    parser.add_argument("--episode-s", type=float, default=10.0, help="episode length, seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/ppo_stepping_stones"))
    args = parser.parse_args()

    venv = VecNormalize(SubprocVecEnv([make_env(args.episode_s)] * args.envs),
                        norm_obs=True, norm_reward=True)
    model = PPO("MultiInputPolicy", venv, n_steps=256, batch_size=64, seed=args.seed,
                device="cpu", verbose=1,
                policy_kwargs={"features_extractor_class": PIARSEncoderExtractor})
    model.learn(total_timesteps=args.timesteps)
    args.out.mkdir(parents=True, exist_ok=True)
    model.save(args.out / "model.zip")
    venv.save(str(args.out / "vecnormalize.pkl"))
    print(f"saved {args.out / 'model.zip'} and {args.out / 'vecnormalize.pkl'}")
    venv.close()


if __name__ == "__main__":
    main()
