"""The moving-bar task: a synthetic check, in seconds, that PI-ARS learns from its images.

Two 8x10 depth images show a bar that moves one pixel per step; the reward is highest when the
first action tracks the bar's column (``1 - |a_0 - target|``), so a policy must read the
images to score above what the best constant action gets (about 5.4 of 12 per episode).
`moving_bar_config` is a small PI-ARS (or end-to-end ARS) run on it: a network of a few
thousand parameters, 3 directions, the serial backend. The PI-ARS and SAC tests and
`benchmarks/piars_moving_bar.py` run it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from piars.algos.pi import PIConfig
from piars.config import (
    ARSConfig,
    BackendConfig,
    Config,
    EnvConfig,
    EvalConfig,
    PolicyConfig,
    TrainConfig,
)
from piars.runtime.replay import ReplayConfig

MOVING_BAR_ID = "piars_check/MovingBar-v0"
H, W = 8, 10


class MovingBarEnv(gym.Env):
    """Two small depth cameras watch a bar that moves one pixel per step; the reward is
    highest when the first action tracks the bar's column (so the images matter).

    Episodes never terminate, unless `end_after_steps` is given: then an episode whose bar
    starts at column 0 terminates after that many steps (the others still end at the time
    limit), so both kinds of episode end appear, as SAC's tests need."""

    def __init__(self, end_after_steps: int | None = None) -> None:
        self.end_after_steps = end_after_steps
        image = gym.spaces.Box(0.0, 3.0, (H, W), np.float32)
        self.observation_space = gym.spaces.Dict({
            "depth_front": image, "depth_rear": image,
            "proprio": gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)})
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        front = np.ones((H, W), np.float32)
        front[:, self.column] = 2.0
        rear = np.ones((H, W), np.float32)
        rear[self.column % H, :] = 2.0
        proprio = np.array([self.speed, self.t / 10.0, 0.5], np.float32)
        return {"depth_front": front, "depth_rear": rear, "proprio": proprio}

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self.column = int(self.np_random.integers(0, W))
        self.start = self.column
        self.speed = float(self.np_random.choice([-1, 1]))
        self.t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        target = 2.0 * self.column / (W - 1) - 1.0
        reward = 1.0 - abs(float(action[0]) - target)
        self.column = int(self.column + self.speed) % W
        self.t += 1
        terminated = (self.end_after_steps is not None and self.start == 0
                      and self.t >= self.end_after_steps)
        return self._obs(), reward, terminated, False, {}


# registered on import, so `moving_bar_config`'s env id resolves in this process (the serial
# backend's rollouts run here)
if MOVING_BAR_ID not in gym.registry:
    gym.register(id=MOVING_BAR_ID, entry_point=MovingBarEnv)


def moving_bar_config(algo: str = "piars", iterations: int = 3, record_fraction: float = 1.0,
                      env_id: str = MOVING_BAR_ID, horizon: int = 12, **pi: Any) -> Config:
    """A small run of `algo` (``piars`` or ``ars_e2e``) on `env_id`; `pi` overrides the PI
    section (batch 16, k 3 otherwise)."""
    pi_config = PIConfig(**{"batch_size": 16, "k": 3, **pi})
    return Config(
        algo=algo, seed=11,
        env=EnvConfig(id=env_id, max_episode_steps=horizon),
        policy=PolicyConfig(name="visual", kwargs={"latent_dim": 16, "camera_features": 8,
                                                   "head_hidden": [8, 8]}),
        ars=ARSConfig(variant="V2-t", num_directions=3, top_directions=2, step_size=0.05,
                      noise_std=0.05, noise_table_size=200_000, record_fraction=record_fraction),
        eval=EvalConfig(every=100, episodes=0),
        backend=BackendConfig(name="serial", workers=1),
        train=TrainConfig(max_iterations=iterations, progress=False),
        extra={"pi": pi_config, "replay": ReplayConfig(capacity_steps=500)},
    )
